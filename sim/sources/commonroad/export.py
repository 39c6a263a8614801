"""``drivemrp scenes export --source commonroad``: every CommonRoad XML file under a root -> one scene file each.

The scenes of a file are built around one recorded vehicle (``commonroad_ego: longest``) or each in turn
(``all``), see :mod:`drivemrp.sim.sources.commonroad.scenario_reader`. Files go to worker processes, one per
core; resumable (a finished ``<file stem>.npz`` is kept); one bad file is logged to ``errors.jsonl`` and skipped;
the summary is the same as the other sources'.
"""

from __future__ import annotations

import time
from pathlib import Path

from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.config import config_to_dict
from drivemrp.errors import DriveMRPError
from drivemrp.run_contract import sampled_file_digest
from drivemrp.sim.sources.export_config import SceneExportConfig
from drivemrp.sim.sources.export_runner import run_over_logs
from drivemrp.sim.sources.export_summary import (claim_export_folder, new_log_result, summarize_export,
                                                  write_log_scenes)


def find_commonroad_files(data_root: Path, config: SceneExportConfig) -> list[Path]:
    if data_root.is_file() and data_root.suffix == ".xml":
        files = [data_root]
    elif data_root.is_dir():
        files = sorted(data_root.rglob("*.xml"))
    else:
        raise DriveMRPError(f"{data_root}: CommonRoad data root not found (a folder of .xml scenarios, or one)")
    if config.logs:
        files = [p for p in files if p.stem in set(config.logs)]
    if not files:
        raise DriveMRPError(f"{data_root}: no CommonRoad scenario files (*.xml)"
                            + (f" named {list(config.logs)}" if config.logs else ""))
    stems = [p.stem for p in files]
    twice = sorted({s for s in stems if stems.count(s) > 1})
    if twice:
        raise DriveMRPError(f"{data_root}: scenario file names {twice} occur twice; scene files are named by them "
                            f"(--set logs=[...] picks some)")
    return files


def export_commonroad_file(path: Path, out_dir: Path, config: SceneExportConfig) -> dict:
    from drivemrp.sim.sources.commonroad.scenario_reader import CommonRoadScenario

    result = new_log_result(path.stem)
    target = out_dir / f"{path.stem}.npz"
    if target.is_file():
        result["status"] = "kept"
        return result
    try:
        start = time.perf_counter()
        scenario = CommonRoadScenario(path)
        result["warnings"] = list(scenario.warnings)
        result["map_build_s"] = round(time.perf_counter() - start, 3)
        start = time.perf_counter()
        limits, every_s, history_s = config.limits, config.anchor_every_s, config.commonroad_min_history_s

        def built():
            for ego in scenario.egos(config.commonroad_ego, limits, every_s, history_s):
                tracks = scenario.ego_frame_tracks(ego)
                for anchor in scenario.anchors(ego, limits, every_s, history_s):
                    yield scenario.build_scene(ego, anchor, limits, config.map_radius_m, tracks)

        write_log_scenes(target, built(), require_camera=config.require_camera, where=str(path), result=result,
                         start_s=start)
    except DriveMRPError as exc:
        result.update(status="failed", error=str(exc))
    return result


def export_commonroad(data_root: str | Path, out_dir: str | Path, config: SceneExportConfig, *,
                      workers: int | None = None, progress: bool = True, ray=None) -> dict:
    data_root, out_dir = Path(data_root), Path(out_dir)
    files = find_commonroad_files(data_root, config)
    ensure_writable_dir(out_dir)
    root = data_root if data_root.is_dir() else data_root.parent
    claim_export_folder(out_dir, source="commonroad", config=config_to_dict(config),
                        inputs={str(p.relative_to(root)): sampled_file_digest(p) for p in files},
                        roots={"data_root": str(data_root.resolve())}, image_root=root.resolve())
    start = time.perf_counter()
    results = run_over_logs(export_commonroad_file, [(p, out_dir, config) for p in files], workers=workers,
                            progress=progress, ray=ray)
    return summarize_export(results, out_dir, time.perf_counter() - start)
