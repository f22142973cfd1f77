"""Training: losses, the pure train step, and the host loop (epochs, checkpoints, metrics)."""
