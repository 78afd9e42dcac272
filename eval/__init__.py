"""eval: see README."""
