"""svrbench.metrics."""
