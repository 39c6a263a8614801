"""``--ray``: the work units as Ray tasks give the one-machine run's bytes (synth in both output modes, scenes
generate), a dead worker is retried, a cluster that cannot be reached is one line, no Ray without ``--ray``
(the reference run checks it)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

SYNTH = ["--num-samples", "16", "--set", "dataset.work_units=3", "--set", "dataset.min_scenes_per_unit=8",
         "--set", "dataset.scenes_per_batch=8", "--set", "simulator.categories.candidates_per_category=6",
         "--workers", "2", "--no-progress"]


def tree_bytes(folder: Path) -> dict[str, bytes]:
    """Every file of a run folder by relative path (the bytes that must match)."""
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*"))
            if path.is_file()}


def _env():
    return {**os.environ, "JAX_PLATFORMS": "cpu", "RAY_DISABLE_IMPORT_WARNING": "1"}


def _drivemrp(*args, check=True, timeout=600):
    result = subprocess.run([sys.executable, "-m", "drivemrp.cli", *args], capture_output=True, text=True,
                            env=_env(), timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f"drivemrp {' '.join(args)} -> {result.returncode}\n{result.stdout}\n{result.stderr}")
    return result


@pytest.fixture(scope="module")
def one_machine_synth(tmp_path_factory):
    """The reference run, on local processes; it also shows that a run without --ray never imports Ray."""
    out = tmp_path_factory.mktemp("ray-baseline") / "dataset"
    script = ("import sys; from drivemrp.cli import main; "
              f"code = main(['synth', '--out', {str(out)!r}, *{SYNTH!r}]); "
              "print('ray imported' if 'ray' in sys.modules else 'no ray'); sys.exit(code)")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=_env(), timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().splitlines()[-1] == "no ray"
    return out


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


@pytest.mark.slow   # multi-process; in the slow job (scripts/test.sh --slow) to keep the suite near 10 min
def test_synth_on_a_local_ray_equals_the_one_machine_run_in_both_output_modes(one_machine_synth, local_ray, tmp_path):
    from drivemrp.cli import main

    expected = tree_bytes(one_machine_synth)
    assert any(name.endswith("bev.png") for name in expected)
    for mode in ("shared", "driver"):
        out = tmp_path / mode
        assert main(["synth", "--out", str(out), *SYNTH, "--ray", "--ray-output", mode]) == 0
        got = tree_bytes(out)
        assert got.keys() == expected.keys(), (mode, sorted(set(got) ^ set(expected))[:5])
        different = [name for name in expected if got[name] != expected[name]]
        assert not different, (mode, different[:5])


def test_scenes_generate_on_ray_equals_the_local_run(local_ray, tmp_path):
    from drivemrp.cli import main

    args = ["--num", "12", "--set", "scenes_per_file=4", "--no-progress"]
    assert main(["scenes", "generate", "--out", str(tmp_path / "local"), *args]) == 0
    expected = tree_bytes(tmp_path / "local")
    for mode in ("shared", "driver"):
        assert main(["scenes", "generate", "--out", str(tmp_path / mode), *args, "--ray", "--ray-output", mode]) == 0
        assert tree_bytes(tmp_path / mode) == expected, mode


def test_a_cluster_that_cannot_be_reached_or_lacks_a_resource_is_one_line(tmp_path):
    unreachable = _drivemrp("synth", "--out", str(tmp_path / "x"), *SYNTH, "--ray", "127.0.0.1:9", check=False,
                            timeout=120)
    assert unreachable.returncode == 2, unreachable.stderr
    lines = [line for line in unreachable.stderr.splitlines() if line.startswith("drivemrp: error:")]
    assert lines and "--ray 127.0.0.1:9: cannot reach the Ray cluster" in lines[0]
    assert "Traceback" not in unreachable.stderr


def test_an_address_that_is_no_ray_head_is_refused_before_ray_tries_it():
    """A port out of range is not wrapped to another one; a listening service that does not speak gRPC (an HTTP
    server, a socket that never answers) is refused at once instead of Ray retrying it for minutes."""
    import http.server
    import socket
    import threading

    from drivemrp.errors import DriveMRPError
    from drivemrp.ray_tasks import probe_address

    with pytest.raises(DriveMRPError, match="port 99999 is not a TCP port"):
        probe_address("127.0.0.1:99999")
    web = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    silent = socket.create_server(("127.0.0.1", 0))   # listens, never answers
    try:
        for port in (web.server_address[1], silent.getsockname()[1]):
            with pytest.raises(DriveMRPError, match="not a Ray head"):
                probe_address(f"127.0.0.1:{port}", timeout_s=1.0)
    finally:
        web.shutdown()
        silent.close()


def test_a_missing_gpu_is_one_line(local_ray, tmp_path, capsys):
    from drivemrp.cli import main

    assert main(["synth", "--out", str(tmp_path / "g"), *SYNTH, "--ray", "--ray-gpus-per-unit", "1"]) == 2
    assert "the cluster has 0 GPU, a unit asks for 1" in capsys.readouterr().err


@pytest.mark.slow
def test_two_node_loopback_cluster_with_a_killed_worker_gives_the_same_bytes(one_machine_synth, tmp_path):
    """A head and a worker node started with `ray start` on loopback; one unit task's worker process is killed
    by its pid while it runs; Ray retries the unit and the dataset still equals the one-machine run."""
    port = 46379
    ray_bin = str(Path(sys.executable).parent / "ray")
    env = {**_env(), "RAY_USAGE_STATS_ENABLED": "0"}
    start = [ray_bin, "start", "--num-cpus", "1", "--disable-usage-stats"]
    subprocess.run([*start, "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                    "--include-dashboard", "false"], check=True, capture_output=True, env=env, timeout=120)
    try:
        subprocess.run([*start, "--address", f"127.0.0.1:{port}", "--node-ip-address", "127.0.0.1"], check=True,
                       capture_output=True, env=env, timeout=120)
        killed, synth_done = [], threading.Event()

        def kill_one_unit_worker():
            # Until a unit task is seen or the run is over: no clock, so a busy machine's late start still counts.
            while not synth_done.is_set() and not killed:
                listing = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
                for line in listing.splitlines():
                    if "ray::_unit_task" in line:
                        time.sleep(1.0)                      # mid-run, not at its first instruction
                        pid = int(line.split()[0])
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
                time.sleep(0.2)

        killer = threading.Thread(target=kill_one_unit_worker)
        killer.start()
        out = tmp_path / "two-node"
        try:
            result = _drivemrp("synth", "--out", str(out), *SYNTH, "--ray", f"127.0.0.1:{port}", "--ray-output",
                               "driver", timeout=600)
        finally:
            synth_done.set()
            killer.join()
        assert killed, "no unit task was seen running"
        assert "dataset:" in result.stdout
        assert tree_bytes(out) == tree_bytes(one_machine_synth)
    finally:
        subprocess.run([ray_bin, "stop", "--force"], capture_output=True, env=env, timeout=120)
