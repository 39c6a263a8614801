"""The scene model (padded arrays + validity masks in the ego frame at t0), its files, validation and statistics."""
