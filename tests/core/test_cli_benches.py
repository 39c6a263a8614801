"""Every ``drivemrp bench`` command of the README through the CLI with tiny inputs, each in its own
process as a user runs it: exit code 0, and a last line of JSON naming the machine and the measured ratio
against the baseline it runs in the same process. (Benchmarks are timed by the commands; this only checks
that they run and report.)"""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO_ROOT

BENCHES = {
    "scenes": ["--num", "20", "--workers", "1"],
    "render": ["--num", "4"],
    "synth": ["--num", "16", "--workers", "1"],
    "sim": ["--quick"],
    "score": ["--quick"],
    "eval": ["--num", "40"],
    "review": ["--quick", "--samples", "60"],
    "export": [],
    "train": ["--batch-sizes", "1", "--steps", "1"],
}


def _numbers(tree):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield key, value
            yield from _numbers(value)
    elif isinstance(tree, list):
        for value in tree:
            yield from _numbers(value)


@pytest.mark.slow
@pytest.mark.parametrize("bench", sorted(BENCHES))
def test_bench_runs_and_reports_machine_and_ratio(bench, tmp_path):
    result = subprocess.run([sys.executable, "-m", "drivemrp.cli", "bench", bench, *BENCHES[bench], "--json"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=900,
                            env={**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(REPO_ROOT)})
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    keys = {key for key, _ in _numbers(report)}
    assert "machine" in keys, sorted(keys)
    assert any("ratio" in key or "speedup" in key or "overhead" in key for key in keys), sorted(keys)
