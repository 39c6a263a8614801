"""``drivemrp scenes export --source nuplan``: log DBs + maps -> one scene file per log, parallel and resumable.

Logs go to worker processes (each keeps the maps it has indexed); a log's
scene file ``<log_name>.npz`` is written atomically, so a rerun skips the
logs already done. A log that cannot be read is logged to ``errors.jsonl``
with its reason and skipped; the summary counts scenes per location and
scenario type and the skipped scenes and logs by reason.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from drivemrp.config import config_to_dict
from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.errors import DriveMRPError
from drivemrp.sim.sources.export_config import SceneExportConfig
from drivemrp.sim.sources.export_runner import run_over_logs
from drivemrp.run_contract import sampled_file_digest
from drivemrp.sim.sources.export_summary import (claim_export_folder, new_log_result, summarize_export,
                                                  write_log_scenes)

_MAPS: dict = {}


def find_logs(data_root: Path, config: SceneExportConfig) -> list[Path]:
    if not data_root.is_dir():
        raise DriveMRPError(f"{data_root}: nuPlan data root not found (set --data-root or NUPLAN_DATA_ROOT)")
    logs = sorted(data_root.rglob("*.db"))
    if config.logs:
        logs = [p for p in logs if p.stem in set(config.logs)]
    if not logs:
        raise DriveMRPError(f"{data_root}: no log DBs (*.db) found" + (" matching --set logs" if config.logs else ""))
    return logs


def find_map(maps_root: Path, map_name: str) -> Path:
    """``<maps_root>/<map_name>/<version>/map.gpkg``; the version from ``nuplan-maps-v1.0.json`` when present.
    Some logs store ``map_version`` with the file suffix (``us-nv-las-vegas-strip.gpkg``); like the devkit,
    the suffix is dropped."""
    map_name = map_name.removesuffix(".gpkg")
    index = maps_root / "nuplan-maps-v1.0.json"
    if index.is_file():
        try:
            version = json.loads(index.read_text(encoding="utf-8"))[map_name]["version"]
            return maps_root / map_name / version / "map.gpkg"
        except (ValueError, KeyError, TypeError):
            pass
    candidates = sorted((maps_root / map_name).glob("*/map.gpkg"))
    if not candidates:
        raise DriveMRPError(f"{maps_root}: no map for '{map_name}' (expected {map_name}/<version>/map.gpkg)")
    return candidates[-1]


def _map_for(path: Path, config: SceneExportConfig) -> tuple[object, float]:
    from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap
    from drivemrp.sim.scene.model import LineType

    key = (str(path), tuple(sorted(config.boundary_types.items())), tuple(config.stop_line_types))
    if key not in _MAPS:
        start = time.perf_counter()
        types = {int(k): LineType(int(v)) for k, v in config.boundary_types.items()}
        _MAPS[key] = (NuPlanMap(path, types, stop_line_types=tuple(config.stop_line_types)),
                      time.perf_counter() - start)
        return _MAPS[key]
    return _MAPS[key][0], 0.0


def export_log(path: Path, maps_root: Path, out_dir: Path, config: SceneExportConfig) -> dict:
    """Export one log; never raises for bad data (the result says what happened)."""
    from drivemrp.sim.sources.nuplan.log_db import LogDB
    from drivemrp.sim.sources.nuplan.scene_builder import LogCamera, anchor_indices, build_scene, check_categories

    target = out_dir / f"{path.stem}.npz"
    result = new_log_result(path.stem)
    if target.is_file():
        result["status"] = "kept"
        return result
    try:
        with LogDB(path) as db:
            log_row = db.log_row()
            if config.locations and log_row["location"] not in config.locations:
                result["status"] = "filtered"
                return result
            nmap, build_s = _map_for(find_map(maps_root, str(log_row["map_version"])), config)
            result["map_build_s"] = round(build_s, 3)
            start = time.perf_counter()
            sweeps = db.ego_sweeps()
            tags = db.scenario_types()
            camera = LogCamera(db, config.camera_channel)
            boxes = db.all_boxes(sweeps["token"])
            track_types = check_categories(db, boxes)
            built = (build_scene(db, sweeps, boxes, track_types, anchor, nmap, camera, log_row, config, tags)
                     for anchor in anchor_indices(sweeps["t"], config, tags, sweeps["token"]))
            write_log_scenes(target, built, require_camera=config.require_camera, where=str(path), result=result,
                             start_s=start)
    except DriveMRPError as exc:
        result.update(status="failed", error=str(exc))
    return result


def export_nuplan(data_root: str | Path, maps_root: str | Path, out_dir: str | Path, config: SceneExportConfig,
                  *, workers: int | None = None, progress: bool = True, ray=None) -> dict:
    data_root, maps_root, out_dir = Path(data_root), Path(maps_root), Path(out_dir)
    if not maps_root.is_dir():
        raise DriveMRPError(f"{maps_root}: nuPlan maps root not found (set --maps-root or NUPLAN_MAPS_ROOT)")
    logs = find_logs(data_root, config)
    ensure_writable_dir(out_dir)
    sensor_root = next((p for p in (data_root / "nuplan-v1.1" / "sensor_blobs", data_root / "sensor_blobs")
                        if p.is_dir()), data_root)
    # Log DBs are GBs: a sampled digest (size, head, tail) tells a replaced or grown log from the one exported.
    claim_export_folder(out_dir, source="nuplan", config=config_to_dict(config),
                        inputs={str(p.relative_to(data_root)): sampled_file_digest(p) for p in logs},
                        roots={"data_root": str(data_root.resolve()), "maps_root": str(maps_root.resolve())},
                        image_root=sensor_root.resolve())
    start = time.perf_counter()
    results = run_over_logs(export_log, [(path, maps_root, out_dir, config) for path in logs], workers=workers,
                            progress=progress, ray=ray)
    return summarize_export(results, out_dir, time.perf_counter() - start)
