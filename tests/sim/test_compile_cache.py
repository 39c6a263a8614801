"""The persistent compilation cache: importing the simulator points JAX at it before anything is compiled."""

import json
import os
import subprocess
import sys

# A program compiled in a fresh interpreter after importing the simulator; prints where JAX keeps the cache.
PROBE = """
import json, sys
import drivemrp.sim
import jax, jax.numpy as jnp
value = float(jax.jit(lambda x: jnp.sin(x) * 2.0 + 1.0)(jnp.float32(0.5)))
print(json.dumps({"dir": jax.config.jax_compilation_cache_dir, "value": value}))
"""


def _run_probe(env_overrides: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")
           and k != "DRIVEMRP_XLA_CACHE_DIR"}
    # Store every program, however quick its compilation (JAX's default keeps only those over 1 s).
    env.update({"JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
                "JAX_PLATFORMS": "cpu", **env_overrides})
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_compiled_programs_are_kept_in_the_chosen_folder_and_reused(tmp_path):
    folder = tmp_path / "xla"
    first = _run_probe({"DRIVEMRP_XLA_CACHE_DIR": str(folder)})
    assert first["dir"] == str(folder)
    kept = sorted(p.name for p in folder.rglob("*") if p.is_file())
    assert kept, "nothing was written to the cache folder"
    second = _run_probe({"DRIVEMRP_XLA_CACHE_DIR": str(folder)})
    assert second["value"] == first["value"]
    assert sorted(p.name for p in folder.rglob("*") if p.is_file()) == kept   # read back, not compiled anew


def test_default_folder_is_under_the_user_cache(tmp_path):
    got = _run_probe({"XDG_CACHE_HOME": str(tmp_path)})
    assert got["dir"] == str(tmp_path / "drivemrp" / "xla")
    assert any((tmp_path / "drivemrp" / "xla").rglob("*"))


def test_empty_setting_turns_the_cache_off(tmp_path):
    got = _run_probe({"DRIVEMRP_XLA_CACHE_DIR": "", "XDG_CACHE_HOME": str(tmp_path)})
    assert got["dir"] is None
    assert not (tmp_path / "drivemrp").exists()


def test_a_folder_the_user_gave_jax_wins(tmp_path):
    mine = tmp_path / "mine"
    got = _run_probe({"JAX_COMPILATION_CACHE_DIR": str(mine), "DRIVEMRP_XLA_CACHE_DIR": str(tmp_path / "ours")})
    assert got["dir"] == str(mine)
    assert not (tmp_path / "ours").exists()
