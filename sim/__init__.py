"""The simulator stage (JAX, never torch): scenes and scene files, procedural scenes, the batched risk synthesis."""

from drivemrp.sim.compile_cache import enable_compile_cache

# Before anything is compiled: reruns load the kernels' compiled programs instead of compiling them again.
enable_compile_cache()
