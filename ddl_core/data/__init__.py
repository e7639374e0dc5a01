"""Data sources: the synthetic renderer (and, later, dataset loaders)."""
