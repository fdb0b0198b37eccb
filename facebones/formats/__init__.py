"""Readers and writers of whole scenes, one module per format (the edge of the package)."""
