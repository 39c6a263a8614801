"""``drivemrp bench export``: nuPlan scene export speed from a warm log, map-index build time apart.

A synthetic log in nuPlan's format (60 s of 20 Hz sweeps, 33 tracked objects)
and a map of 1,501 two-lane roads (4,500 boundaries); one scene per 0.1 s anchor (540 scenes).
Measured in one process: the map index build, then scenes/s exporting the
log with the map built. Baseline in the same run: the same export with
brute-force map queries instead of the STRtree index.
Target (issue 5): >= 50 scenes/s per core.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from drivemrp.machine import describe_machine, print_bench_report

TARGET_SCENES_PER_S_PER_CORE = 50.0


def run_export_bench(*, as_json: bool) -> int:
    from drivemrp.sim.sources.nuplan import export_job
    from drivemrp.sim.sources.nuplan import fixture_writer as fx
    from drivemrp.sim.sources.export_config import SceneExportConfig
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap
    from drivemrp.sim.scene.model import LineType

    config = SceneExportConfig(anchor_every_s=0.1)
    types = {int(k): LineType(int(v)) for k, v in config.boundary_types.items()}
    figures = {}
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-export-") as folder:
        root = Path(folder)
        data_root, maps_root = fx.write_dataset(root, sweeps=1200, extra_vehicles=30, parallel_roads=1500,
                                                images=False)
        log = next(data_root.rglob("*.db"))
        map_path = export_job.find_map(maps_root, "us-nv-las-vegas-strip")
        for name, use_index in (("baseline_brute_force_map_queries", False), ("indexed", True)):
            start = time.perf_counter()
            nmap = NuPlanMap(map_path, types, use_index=use_index)
            build_s = time.perf_counter() - start
            export_job._MAPS[str(map_path)] = (nmap, build_s)        # the worker's map cache, warm
            out = root / f"scenes-{name}"
            out.mkdir()
            result = export_job.export_log(log, maps_root, out, config)
            figures[name] = {"scenes": result["scenes"], "seconds": result["export_s"],
                             "scenes_per_s": round(result["scenes"] / result["export_s"], 1),
                             "map_index_build_s": round(build_s, 3)}
        export_job._MAPS.clear()
    rate = figures["indexed"]["scenes_per_s"]
    baseline = figures["baseline_brute_force_map_queries"]["scenes_per_s"]
    result = {"benchmark": "export", "machine": describe_machine(), "per_core": True, **figures,
              "scenes_per_s_per_core": rate, "speedup_vs_brute_force": round(rate / baseline, 2),
              "target_scenes_per_s_per_core": TARGET_SCENES_PER_S_PER_CORE,
              "ratio_to_target": round(rate / TARGET_SCENES_PER_S_PER_CORE, 2)}
    lines = [f"map index build (1,501 roads, {figures['indexed']['map_index_build_s']} s) apart; one process:",
             f"baseline, brute-force map queries: {baseline:8.1f} scenes/s",
             f"export from a warm log, STRtree map queries: {rate:8.1f} scenes/s per core "
             f"({figures['indexed']['scenes']} scenes in {figures['indexed']['seconds']} s)",
             f"speedup vs baseline {result['speedup_vs_brute_force']}x; vs the {TARGET_SCENES_PER_S_PER_CORE:.0f} "
             f"scenes/s per core target: {result['ratio_to_target']}x"]
    return print_bench_report(result, lines, as_json=as_json)
