"""``drivemrp bench export --source commonroad --data-root DIR``: CommonRoad export scenes/s per core.

Every ``*.xml`` under DIR exported in one process, every recorded car in turn as the ego (``--ego all``):
reading the file with commonroad-io and building its map and tracks, then building and validating each scene.
Baseline in the same run: the same scenes built with brute-force map queries instead of the STRtree index.
Target: >= 50 scenes/s per core for the whole export (reading included).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from drivemrp.machine import describe_machine, print_bench_report

TARGET_SCENES_PER_S_PER_CORE = 50.0


def _export_seconds(files: list[Path], config, use_index: bool) -> tuple[int, float, float]:
    """(scenes, seconds reading, seconds building) for every file, in this process."""
    from drivemrp.sim.scene.model import scene_from_flat
    from drivemrp.sim.sources.commonroad.scenario_reader import CommonRoadScenario

    scenes, read_s, build_s = 0, 0.0, 0.0
    limits, every_s, history_s = config.limits, config.anchor_every_s, config.commonroad_min_history_s
    for path in files:
        start = time.perf_counter()
        scenario = CommonRoadScenario(path)
        scenario.vector_map.use_index = use_index
        read_s += time.perf_counter() - start
        start = time.perf_counter()
        for ego in scenario.egos("all", limits, every_s, history_s):
            tracks = scenario.ego_frame_tracks(ego)
            for anchor in scenario.anchors(ego, limits, every_s, history_s):
                flat, meta = scenario.build_scene(ego, anchor, limits, config.map_radius_m, tracks)
                scene_from_flat(flat).validate(source=meta.scene_id)
                scenes += 1
        build_s += time.perf_counter() - start
    return scenes, read_s, build_s


def run_commonroad_export_bench(data_root: Path, *, as_json: bool) -> int:
    from drivemrp.sim.sources.commonroad.export import find_commonroad_files
    from drivemrp.sim.sources.export_config import SceneExportConfig

    config = dataclasses.replace(SceneExportConfig(), commonroad_ego="all")
    files = find_commonroad_files(Path(data_root), config)
    _export_seconds(files[:1], config, True)   # imports and first-call costs out of the figures
    figures = {}
    for name, use_index in (("baseline_brute_force_map_queries", False), ("indexed", True)):
        scenes, read_s, build_s = _export_seconds(files, config, use_index)
        figures[name] = {"scenes": scenes, "read_s": round(read_s, 3), "build_s": round(build_s, 3),
                         "scenes_per_s": round(scenes / (read_s + build_s), 1),
                         "build_scenes_per_s": round(scenes / build_s, 1)}
    rate = figures["indexed"]["scenes_per_s"]
    baseline = figures["baseline_brute_force_map_queries"]["scenes_per_s"]
    result = {"benchmark": "export_commonroad", "machine": describe_machine(), "per_core": True, "files": len(files),
              **figures, "scenes_per_s_per_core": rate, "speedup_vs_brute_force": round(rate / baseline, 2),
              "target_scenes_per_s_per_core": TARGET_SCENES_PER_S_PER_CORE,
              "ratio_to_target": round(rate / TARGET_SCENES_PER_S_PER_CORE, 2)}
    indexed = figures["indexed"]
    lines = [f"{len(files)} CommonRoad files, {indexed['scenes']} scenes (every car as the ego), one process:",
             f"baseline, brute-force map queries: {baseline:8.1f} scenes/s",
             f"export (read {indexed['read_s']} s + build {indexed['build_s']} s): {rate:8.1f} scenes/s per core "
             f"(building alone {indexed['build_scenes_per_s']} scenes/s)",
             f"speedup vs baseline {result['speedup_vs_brute_force']}x; vs the {TARGET_SCENES_PER_S_PER_CORE:.0f} "
             f"scenes/s per core target: {result['ratio_to_target']}x"]
    return print_bench_report(result, lines, as_json=as_json)
