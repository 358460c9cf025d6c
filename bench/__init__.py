"""svrbench.bench."""
