"""JAX's persistent compilation cache for the simulator's kernels.

The synthesis and scoring kernels take seconds each to compile on a CPU (the synthesis kernel about 5 s,
the scoring one about 3.5 s), which every run of ``synth``, ``score`` or ``simulate`` would pay again.
With the cache a rerun with the same shapes loads the compiled program instead. Only programs that took at
least a second to compile are stored (JAX's default threshold), so the folder holds a few MB.

Where: ``$DRIVEMRP_XLA_CACHE_DIR`` if set (empty: no cache), else ``$XDG_CACHE_HOME/drivemrp/xla`` or
``~/.cache/drivemrp/xla``. A ``JAX_COMPILATION_CACHE_DIR`` the user set wins over both. The cache only
changes how long a run takes, never its results: a cached program is the one XLA would compile.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ENV_DIR = "DRIVEMRP_XLA_CACHE_DIR"
MAX_SIZE_BYTES = 512 * 2**20   # least recently used programs are removed past this


def cache_dir() -> Path | None:
    """The folder the cache is kept in, or None where ``$DRIVEMRP_XLA_CACHE_DIR`` is set empty."""
    chosen = os.environ.get(ENV_DIR)
    if chosen is not None:
        return Path(chosen).expanduser() if chosen.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drivemrp" / "xla"


def enable_compile_cache() -> Path | None:
    """Point JAX at the cache folder, before anything is compiled; returns the folder in use (None: none).

    Through the environment where JAX is not imported yet (then the render workers and any subprocess
    share it too), through ``jax.config`` where it is. Never replaces a folder the user chose for JAX."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    folder = cache_dir()
    if folder is None:
        return None
    if "jax" in sys.modules:
        import jax

        if jax.config.jax_compilation_cache_dir:
            return Path(jax.config.jax_compilation_cache_dir)
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_compilation_cache_max_size", MAX_SIZE_BYTES)
    else:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
        os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(MAX_SIZE_BYTES))
    return folder
