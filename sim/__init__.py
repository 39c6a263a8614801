"""The simulator stage (JAX, never torch): scenes and scene files, procedural scenes, the batched risk synthesis."""
