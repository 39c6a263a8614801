"""The ``drivemrp score`` job's memory and throughput, for ``drivemrp bench score``.

Each run is the real command in a child process on procedural scenes, so its peak resident memory is the
job's own (``getrusage`` of the child): candidate files of two sizes, four times apart (a streamed job's peak
does not grow with the file), and one candidate of 100,000 poses (resampling linear in poses). The candidates
are the simulator's own trajectories of those scenes, written as a planner would write them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_LONG_CANDIDATE_MB = 1000   # one candidate of 100,000 poses scored under 1 GB


def _write_candidates(scenes_dir: Path, path: Path, count: int) -> None:
    """``count`` candidates (the synthesis kernel's trajectories of the scenes, cycled) as JSONL."""
    from drivemrp.config import load_config
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.files import read_scene_shard
    from drivemrp.sim.synthesis.config import SimulatorConfig
    from drivemrp.sim.synthesis.kernel import synthesize

    shard = read_scene_shard(sorted(scenes_dir.glob("*.npz"))[0])
    config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=8"])
    batch = synthesize(shard.scenes, config, RulesConfig(), seed=1, scene_ids=[m.scene_id for m in shard.metas])
    t = [round(float(v), 3) for v in batch.future_time_s]
    x, y = np.round(batch.arrays["trajectory.x_m"], 3), np.round(batch.arrays["trajectory.y_m"], 3)
    with open(path, "w") as handle:
        for k in range(count):
            row = k % len(batch)
            handle.write(json.dumps({"scene_id": batch.scene_ids[row], "candidate_id": k, "t_s": t,
                                     "x_m": x[row].tolist(), "y_m": y[row].tolist()}) + "\n")


def _write_long_candidate(scenes_dir: Path, path: Path, poses: int) -> None:
    """One candidate of ``poses`` poses over 8 s: a gentle acceleration along the ego's axis."""
    from drivemrp.sim.scene.files import read_scene_shard

    scene_id = read_scene_shard(sorted(scenes_dir.glob("*.npz"))[0]).metas[0].scene_id
    t = np.linspace(0.0, 8.0, poses)
    path.write_text(json.dumps({"scene_id": scene_id, "candidate_id": "long", "t_s": t.round(7).tolist(),
                                "x_m": (5.0 * t + 0.2 * t ** 2).round(4).tolist(), "y_m": [0.0] * poses}) + "\n")


def _run_score(scenes_dir: Path, candidates: Path, out: Path) -> dict:
    """``drivemrp score`` in a child process: its seconds and peak resident memory (MB, that child's own:
    ``os.wait4`` returns the resources of the one process it waited for)."""
    log = out.with_name(out.name + ".log")
    start = time.perf_counter()
    with open(log, "wb") as stderr:   # a file, not a pipe: nothing reads a pipe while wait4 waits
        child = subprocess.Popen([sys.executable, "-m", "drivemrp.cli", "score", "--scenes", str(scenes_dir),
                                  "--trajectories", str(candidates), "--out", str(out), "--no-progress"],
                                 stdout=subprocess.DEVNULL, stderr=stderr,
                                 env={**os.environ, "JAX_PLATFORMS": os.environ.get("JAX_PLATFORMS", "cpu")})
        _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise RuntimeError(f"drivemrp score exited {child.returncode}: {log.read_text(errors='replace')[-2000:]}")
    with open(out) as handle:
        scored = sum(1 for _ in handle)
    return {"seconds": round(seconds, 2), "peak_rss_mb": round(usage.ru_maxrss / 1024, 1), "scored": scored}


def run_score_job_bench(*, quick: bool) -> dict:
    """The job's figures: peak RSS at two file sizes, candidates per second (whole command, start-up included)
    and the peak RSS of one 100,000-pose candidate."""
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
    from drivemrp.sim.sources.procedural.generation_job import generate_scene_files

    small = 4_000 if quick else 25_000
    with tempfile.TemporaryDirectory(prefix="drivemrp-score-bench-") as tmp:
        root = Path(tmp)
        generate_scene_files(ProceduralSceneConfig(), num_scenes=32, seed=5, out_dir=root / "scenes", workers=1,
                             shard_index=0, num_shards=1, progress=False)
        _write_long_candidate(root / "scenes", root / "long.jsonl", 100_000)
        long_run = _run_score(root / "scenes", root / "long.jsonl", root / "long-out.jsonl")
        runs = []
        for count in (small, 4 * small):
            _write_candidates(root / "scenes", root / f"c{count}.jsonl", count)
            run = _run_score(root / "scenes", root / f"c{count}.jsonl", root / f"o{count}.jsonl")
            runs.append({"candidates": count, **run, "candidates_per_s": round(count / run["seconds"], 1)})
            (root / f"c{count}.jsonl").unlink()
    return {"long_candidate": {"poses": 100_000, **long_run, "target_peak_rss_mb": TARGET_LONG_CANDIDATE_MB},
            "files": runs, "peak_rss_growth": round(runs[1]["peak_rss_mb"] / runs[0]["peak_rss_mb"], 3)}


def job_lines(job: dict) -> list[str]:
    small, large = job["files"]
    long = job["long_candidate"]
    return [f"score job (the command, in a child process): {small['candidates']} candidates "
            f"{small['candidates_per_s']:.0f}/s peak RSS {small['peak_rss_mb']:.0f} MB; {large['candidates']} "
            f"candidates {large['candidates_per_s']:.0f}/s peak RSS {large['peak_rss_mb']:.0f} MB "
            f"(x{job['peak_rss_growth']} for 4x the file: streamed)",
            f"one candidate of {long['poses']:,} poses: peak RSS {long['peak_rss_mb']:.0f} MB "
            f"(target < {long['target_peak_rss_mb']} MB), {long['seconds']} s"]
