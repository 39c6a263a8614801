"""The simulator stage (JAX, never torch): scenes, scene files, procedural scenes and, next, synthesis kernels."""
