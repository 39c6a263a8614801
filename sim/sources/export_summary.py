"""A log's scene file and what a ``scenes export`` run did: per-log results, counts, ``export_summary.json``.

A per-log result: ``{"log", "status" (written | kept | filtered | empty | failed), "scenes", "locations",
"types", "skipped" (scene reasons), "map_build_s", "export_s", "error" (when failed)}``.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text


MANIFEST_FILE = "manifest.json"


def claim_export_folder(out_dir: Path, *, source: str, config: dict, inputs: dict, roots: dict,
                        image_root: Path) -> None:
    """The run contract of ``scenes export``: ``manifest.json`` records the source, its roots, the config, the
    code version and a digest per input; a rerun of another is refused naming the keys (the finished logs of
    this one are kept). ``image_root`` sits beside the fingerprint for ``synth --source scenes``."""
    from drivemrp import __version__
    from drivemrp.run_contract import claim_run

    fingerprint = {"source": source, "roots": roots, "config": config, "inputs": inputs, "code_version": __version__}
    claim_run(out_dir / MANIFEST_FILE, fingerprint, owner=out_dir, what="export",
              extra={"format": "drivemrp-scene-folder", "source": source, "image_root": str(image_root),
                     **roots, "config": config})


def new_log_result(name: str) -> dict:
    """A log's result before its export (see the module docstring)."""
    return {"log": name, "status": "written", "scenes": 0, "locations": {}, "types": {}, "skipped": {},
            "map_build_s": 0.0, "export_s": 0.0}


def summarize_export(results: list[dict], out_dir: Path, seconds: float) -> dict:
    failed = [r for r in results if r["status"] == "failed"]
    warnings = [{"log": r["log"], "warning": w} for r in results for w in r.get("warnings", [])]
    if failed or warnings:
        with (out_dir / "errors.jsonl").open("a", encoding="utf-8") as handle:
            for r in failed:
                handle.write(json.dumps({"log": r["log"], "error": r["error"]}) + "\n")
            for w in warnings:
                handle.write(json.dumps(w) + "\n")
    summary = {"logs": len(results), "by_status": dict(Counter(r["status"] for r in results)),
               "scenes": sum(r["scenes"] for r in results), "locations": Counter(), "types": Counter(),
               "skipped_scenes": Counter(), "failed": [{"log": r["log"], "error": r["error"]} for r in failed],
               "warnings": warnings,
               "map_build_s": round(sum(r.get("map_build_s", 0.0) for r in results), 3),
               "export_s": round(sum(r.get("export_s", 0.0) for r in results), 3), "seconds": round(seconds, 2)}
    for r in results:
        summary["locations"].update(r["locations"])
        summary["types"].update(r["types"])
        summary["skipped_scenes"].update(r["skipped"])
    summary = {k: dict(v) if isinstance(v, Counter) else v for k, v in summary.items()}
    atomic_write_text(out_dir / "export_summary.json", json.dumps(summary, indent=2, sort_keys=True))
    return summary


def summary_lines(summary: dict) -> list[str]:
    lines = [f"logs: {summary['logs']} ({', '.join(f'{k} {v}' for k, v in sorted(summary['by_status'].items()))}); "
             f"scenes written: {summary['scenes']} in {summary['seconds']} s"]
    if summary["locations"]:
        lines.append("scenes per location: " + ", ".join(f"{k} {v}" for k, v in sorted(summary["locations"].items())))
    if summary["types"]:
        top = sorted(summary["types"].items(), key=lambda kv: -kv[1])[:10]
        lines.append("scenes per scenario type: " + ", ".join(f"{k} {v}" for k, v in top))
    if summary["skipped_scenes"]:
        lines.append("scenes skipped: " + "; ".join(f"{k} {v}" for k, v in summary["skipped_scenes"].items()))
    for failure in summary["failed"][:10]:
        lines.append(f"log skipped: {failure['log']}: {failure['error']}")
    for warning in summary.get("warnings", [])[:10]:
        lines.append(f"warning: {warning['log']}: {warning['warning']}")
    return lines


def write_log_scenes(target: Path, built, *, require_camera: bool, where: str, result: dict, start_s: float) -> None:
    """Validate a log's scenes and write them as one scene file; fills ``result`` (see the module docstring).

    ``built`` yields ``(flat arrays, SceneMeta)``; a scene without a camera image (when one is required) or one that
    fails validation is counted by reason, never written.
    """
    import time

    from drivemrp.errors import DriveMRPError
    from drivemrp.sim.scene.model import scene_from_flat, stack_scenes
    from drivemrp.sim.scene.files import write_scene_shard

    scenes, metas, skipped = [], [], Counter()
    for flat, meta in built:
        if require_camera and meta.camera_image_path is None:
            skipped["no camera image at t0"] += 1
            continue
        scene = scene_from_flat(flat)
        try:
            scene.validate(source=f"{where}:{meta.scene_id}")
        except DriveMRPError as exc:
            skipped[f"invalid scene: {str(exc).split(': ', 1)[-1][:80]}"] += 1
            continue
        scenes.append(scene)
        metas.append(meta)
    result["skipped"] = dict(skipped)
    if not scenes:
        result["status"] = "empty"
        return
    write_scene_shard(target, stack_scenes(scenes), metas)
    result.update(scenes=len(scenes), export_s=round(time.perf_counter() - start_s, 3),
                  locations=dict(Counter(m.location for m in metas)),
                  types=dict(Counter(m.scenario_type for m in metas)))
