"""The model registry: a committed manifest, and fetched, hash-checked files."""
