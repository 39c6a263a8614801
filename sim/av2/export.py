"""``drivemrp scenes export --source av2``: every AV2 log folder under a root -> one scene file per log.

A log folder is one holding ``city_SE3_egovehicle.feather``. Resumable (a
finished ``<log id>.npz`` is kept), one bad log is logged to ``errors.jsonl``
and skipped; the summary is the same as nuPlan's.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text
from drivemrp.config import config_to_dict
from drivemrp.errors import DriveMRPError
from drivemrp.sim.export_config import SceneExportConfig
from drivemrp.sim.export_summary import summarize_export, write_log_scenes


def find_av2_logs(data_root: Path, config: SceneExportConfig) -> list[Path]:
    if not data_root.is_dir():
        raise DriveMRPError(f"{data_root}: AV2 data root not found")
    logs = sorted(p.parent for p in data_root.rglob("city_SE3_egovehicle.feather"))
    if config.logs:
        logs = [p for p in logs if p.name in set(config.logs)]
    if not logs:
        raise DriveMRPError(f"{data_root}: no AV2 log folders (with city_SE3_egovehicle.feather)")
    return logs


def export_av2_log(folder: Path, out_dir: Path, config: SceneExportConfig, image_prefix: str = "") -> dict:
    from drivemrp.sim.av2.log_reader import Av2Log, read_vector_map

    result = {"log": folder.name, "status": "written", "scenes": 0, "locations": {}, "types": {}, "skipped": {},
              "map_build_s": 0.0, "export_s": 0.0}
    target = out_dir / f"{folder.name}.npz"
    if target.is_file():
        result["status"] = "kept"
        return result
    try:
        start = time.perf_counter()
        log = Av2Log(folder)
        vmap = read_vector_map(log.map_path)
        result["map_build_s"] = round(time.perf_counter() - start, 3)
        start = time.perf_counter()
        built = (log.build_scene(anchor, vmap, config.limits, config.map_radius_m, config.step_tolerance_s,
                                 image_prefix) for anchor in log.anchors(config.limits, config.anchor_every_s))
        write_log_scenes(target, built, require_camera=config.require_camera, where=str(folder), result=result,
                         start_s=start)
    except DriveMRPError as exc:
        result.update(status="failed", error=str(exc))
    return result


def export_av2(data_root: str | Path, out_dir: str | Path, config: SceneExportConfig, *, progress: bool = True) -> dict:
    data_root, out_dir = Path(data_root), Path(out_dir)
    logs = find_av2_logs(data_root, config)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DriveMRPError(f"{out_dir}: cannot create the output folder ({exc.strerror or exc})") from None
    # Camera image paths are written relative to the data root, which is the folder's image root.
    atomic_write_text(out_dir / "manifest.json", json.dumps({
        "format": "drivemrp-scene-folder", "source": "av2", "data_root": str(data_root.resolve()),
        "image_root": str(data_root.resolve()), "config": config_to_dict(config)}, indent=2))
    from tqdm import tqdm

    start = time.perf_counter()
    results = []
    for folder in tqdm(logs, unit="log", desc="export", disable=not progress, dynamic_ncols=True):
        results.append(export_av2_log(folder, out_dir, config, str(folder.relative_to(data_root))))
    return summarize_export(results, out_dir, time.perf_counter() - start)
