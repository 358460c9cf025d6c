"""svrbench.reports."""
