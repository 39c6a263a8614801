"""``drivemrp bench scenes``: procedural scene throughput, with the baseline measured in the same run.

Baseline: generating and validating scenes in one process, nothing written.
Measured: the ``scenes generate`` job end to end (all workers, compressed scene
files on disk, atomic writes). Target (issue 2): >= 200 scenes/s on 2 cores.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from drivemrp.machine import describe_machine, print_bench_report
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.sources.procedural.generation_job import generate_scene_files

TARGET_SCENES_PER_S = 200.0


def run_scene_bench(config: ProceduralSceneConfig, *, num_scenes: int, workers: int | None, as_json: bool) -> int:
    machine = describe_machine()
    baseline_count = max(50, num_scenes // 4)
    generate_scene(config, 12345, 0)  # warm caches and imports outside the timing
    start = time.perf_counter()
    for index in range(baseline_count):
        scene, _ = generate_scene(config, 12345, index)
        scene.validate()
    baseline_s = time.perf_counter() - start
    baseline_rate = baseline_count / baseline_s

    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-") as folder:
        summary = generate_scene_files(config, num_scenes=num_scenes, seed=12345, out_dir=folder,
                                       workers=workers, progress=False)
        size_bytes = sum(p.stat().st_size for p in Path(folder).glob("*.npz"))
    job_rate = summary.scenes_per_s
    result = {
        "benchmark": "scenes", "num_scenes": num_scenes, "machine": machine,
        "workers": workers or machine["cores"],
        "baseline_one_process_scenes_per_s": round(baseline_rate, 1),
        "scenes_per_s": round(job_rate, 1),
        "speedup_vs_one_process": round(job_rate / baseline_rate, 2),
        "target_scenes_per_s": TARGET_SCENES_PER_S,
        "ratio_to_target": round(job_rate / TARGET_SCENES_PER_S, 2),
        "bytes_per_scene": int(size_bytes / max(summary.scenes_written, 1)),
        "numpy": np.__version__,
    }
    return print_bench_report(result, [
        f"baseline, one process, generate + validate: {baseline_rate:8.1f} scenes/s ({baseline_count} scenes)",
        f"scenes generate job, {result['workers']} workers, files on disk: {job_rate:8.1f} scenes/s "
        f"({num_scenes} scenes, {result['bytes_per_scene'] / 1024:.0f} KiB per scene)",
        f"speedup vs one process: {result['speedup_vs_one_process']:.2f}x; "
        f"vs the {TARGET_SCENES_PER_S:.0f} scenes/s target: {result['ratio_to_target']:.2f}x"], as_json=as_json)
