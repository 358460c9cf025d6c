"""svrbench.methods."""
