"""``drivemrp scenes export --source av2``: every AV2 log folder under a root -> one scene file per log.

Two kinds of folder count as a log: a sensor / scenario-mining log (holding
``city_SE3_egovehicle.feather``, read by :mod:`drivemrp.sim.sources.av2.log_reader`)
and a motion-forecasting scenario (holding ``scenario_*.parquet``, read by
:mod:`drivemrp.sim.sources.av2.forecasting`). Logs go to worker processes, one per
core. Resumable (a finished ``<folder name>.npz`` is kept), one bad log is
logged to ``errors.jsonl`` and skipped; the summary is the same as nuPlan's.
"""

from __future__ import annotations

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


def find_av2_logs(data_root: Path, config: SceneExportConfig) -> list[Path]:
    if not data_root.is_dir():
        raise DriveMRPError(f"{data_root}: AV2 data root not found")
    # A sensor log is found by any of its tables, so that one missing city_SE3_egovehicle.feather is reported
    # (the log fails with the file's name) instead of the log not being seen at all.
    logs = sorted({p.parent for name in ("city_SE3_egovehicle.feather", "annotations.feather",
                                         "annotations_with_ego.feather") for p in data_root.rglob(name)}
                  | {p.parent for p in data_root.rglob("scenario_*.parquet")})
    if config.logs:
        logs = [p for p in logs if p.name in set(config.logs)]
    if not logs:
        raise DriveMRPError(f"{data_root}: no AV2 log folders (with city_SE3_egovehicle.feather or "
                            f"scenario_*.parquet)")
    return logs


def _log_digest(folder: Path) -> dict[str, str]:
    """Digests of a log's table, map and calibration files (not its camera images: thousands of JPEGs that the
    scene files only name)."""
    files = [p for p in sorted(folder.rglob("*")) if p.suffix in (".feather", ".parquet", ".json") and p.is_file()]
    return {str(p.relative_to(folder)): sampled_file_digest(p) for p in files}


def export_av2_log(folder: Path, out_dir: Path, config: SceneExportConfig, image_prefix: str = "") -> dict:
    from drivemrp.sim.sources.av2.forecasting import Av2ForecastScenario, find_scenario_file
    from drivemrp.sim.sources.av2.log_reader import Av2Log, read_vector_map

    result = new_log_result(folder.name)
    target = out_dir / f"{folder.name}.npz"
    if target.is_file():
        result["status"] = "kept"
        return result
    try:
        start = time.perf_counter()
        if find_scenario_file(folder) is not None:   # motion forecasting: no camera, a fixed 10 Hz grid
            log, options = Av2ForecastScenario(folder), {}
        else:
            log, options = Av2Log(folder), {"tolerance_s": config.step_tolerance_s, "image_prefix": image_prefix}
        result["warnings"] = list(getattr(log, "warnings", []))
        vmap = read_vector_map(log.map_path)
        result["map_build_s"] = round(time.perf_counter() - start, 3)
        start = time.perf_counter()
        built = (log.build_scene(anchor, vmap, config.limits, config.map_radius_m, **options)
                 for anchor in log.anchors(config.limits, config.anchor_every_s))
        write_log_scenes(target, built, require_camera=config.require_camera, where=str(folder), result=result,
                         start_s=start)
    except DriveMRPError as exc:
        result.update(status="failed", error=str(exc))
    return result


def export_av2(data_root: str | Path, out_dir: str | Path, config: SceneExportConfig, *, workers: int | None = None,
               progress: bool = True, ray=None) -> dict:
    data_root, out_dir = Path(data_root), Path(out_dir)
    logs = find_av2_logs(data_root, config)
    ensure_writable_dir(out_dir)
    # Camera image paths are written relative to the data root, which is the folder's image root.
    claim_export_folder(out_dir, source="av2", config=config_to_dict(config),
                        inputs={str(folder.relative_to(data_root)): _log_digest(folder) for folder in logs},
                        roots={"data_root": str(data_root.resolve())}, image_root=data_root.resolve())
    start = time.perf_counter()
    jobs = [(folder, out_dir, config, str(folder.relative_to(data_root))) for folder in logs]
    results = run_over_logs(export_av2_log, jobs, workers=workers, progress=progress, ray=ray)
    return summarize_export(results, out_dir, time.perf_counter() - start)
