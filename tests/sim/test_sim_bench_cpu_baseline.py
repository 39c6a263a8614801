"""``bench sim`` on an accelerator also times the kernel on the host CPU (the ratio a GPU figure is read
against). No GPU here: the accelerator is JAX's default backend reported as "gpu", the kernel a small jitted
function; what is checked is that the CPU figure is taken on the CPU device and only when an accelerator leads."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from drivemrp.sim.synthesis import bench


def test_no_cpu_baseline_when_the_cpu_is_the_device():
    kernel = jax.jit(lambda prepared, keys: prepared * 2 + keys)
    assert bench._cpu_rate(kernel, jnp.ones(8), jnp.ones(8), candidates=8, repeats=1) is None


def test_the_cpu_baseline_runs_on_the_host_cpu_when_an_accelerator_leads(monkeypatch):
    devices_seen = []
    compiled = jax.jit(lambda prepared, keys: prepared * 2 + keys)

    def kernel(prepared, keys):
        devices_seen.append({device.platform for device in prepared.devices() | keys.devices()})
        return compiled(prepared, keys)

    monkeypatch.setattr(bench.jax, "default_backend", lambda: "gpu")
    rate = bench._cpu_rate(kernel, jnp.ones(64), jnp.ones(64), candidates=640, repeats=2)
    assert rate is not None and rate > 0
    assert len(devices_seen) == 3 and all(platforms == {"cpu"} for platforms in devices_seen)  # compile + 2 timed
