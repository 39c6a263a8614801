"""Built-in procedural scenes: the default source when no dataset is on disk."""
