"""train: see README."""
