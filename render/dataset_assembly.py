"""The dataset's index files from the unit records (``assemble_dataset``), shard merging, the closing table.

Everything is built from the per-unit records sorted by sample id, so a
resumed run, a merged set of shards and an uninterrupted run write the same
bytes.
"""

from __future__ import annotations

import json
import os
import shutil
from collections import Counter
from pathlib import Path

from drivemrp.atomic_io import atomic_directory, atomic_write_text
from drivemrp.errors import DriveMRPError
from drivemrp.prompts import BevMarks
from drivemrp.render.dataset_layout import write_gallery, write_llamafactory, write_metadata, write_split_files
from drivemrp.render.run_folder import RUN_FILE, load_unit, prepare_out_dir, unit_path
from drivemrp.dataset_format import SPLITS, sample_folder
from drivemrp.risk_labels import LABELS_IN_ORDER

ERRORS_FILE = "errors.jsonl"
LOGGED_VERDICTS_FILE = "logged_verdicts.jsonl"   # every scene's logged drive as the rules judge it, kept or not


def _sum_stats(records: list[dict]) -> dict:
    total = {"scenes_used": 0, "generated": Counter(), "kept_by_rules": Counter(), "dropped": Counter(),
             "selection_rejected": Counter(), "shortfall": Counter(), "logged_future": Counter(),
             "transplants_scored": Counter(), "transplanted_samples": Counter()}
    for record in records:
        for key, value in record["stats"].items():
            if key == "scenes_used":
                total[key] += value
            else:
                total.setdefault(key, Counter()).update(value)
    return {k: dict(sorted(v.items())) if isinstance(v, Counter) else v for k, v in total.items()}


def assemble_dataset(out_dir: Path, records: list[dict], run: dict, *, complete: bool) -> dict:
    """Write the split JSONL, the LLaMA-Factory export, errors, metadata and the gallery from unit records."""
    samples = sorted((s for r in records for s in r["samples"]), key=lambda s: s["id"])
    errors = sorted((e for r in records for e in r["errors"]), key=lambda e: json.dumps(e, sort_keys=True))
    stats = _sum_stats(records)
    marks = BevMarks.of_config(run["config"])
    write_split_files(out_dir, samples, marks=marks)
    write_llamafactory(out_dir, samples, marks=marks)
    atomic_write_text(out_dir / ERRORS_FILE, "".join(json.dumps(e, sort_keys=True) + "\n" for e in errors))
    verdicts = sorted((v for r in records for v in r.get("logged_verdicts", [])), key=lambda v: v["scene_id"])
    atomic_write_text(out_dir / LOGGED_VERDICTS_FILE, "".join(json.dumps(v, sort_keys=True) + "\n" for v in verdicts))
    config = dict(run["config"])
    config.pop("workers", None)
    if not complete:
        stats["units"] = sorted(r["unit"] for r in records)
        stats["shard"] = {"index": run["shard_index"], "of": run["num_shards"]}
    metadata = write_metadata(out_dir, samples, config=config, source=run["source"], stats=stats, errors=errors)
    write_gallery(out_dir, samples)
    return {"num_samples": len(samples), "counts": metadata["counts"], "dropped": stats["dropped"],
            "shortfall": stats["shortfall"], "errors": len(errors), "complete": complete,
            "selection_rejected": stats["selection_rejected"], "scenes_used": stats["scenes_used"],
            "caption_sources": metadata["caption_sources"]}


def merge_datasets(out_dir: str | Path, shard_dirs: list[str | Path]) -> dict:
    """Join shard folders of one run into ``out_dir``: the same files as a single-machine run."""
    out_dir = Path(out_dir)
    runs = []
    for folder in map(Path, shard_dirs):
        try:
            runs.append((folder, json.loads((folder / RUN_FILE).read_text(encoding="utf-8"))))
        except (OSError, ValueError) as exc:
            raise DriveMRPError(f"{folder / RUN_FILE}: not a synth output folder ({exc})") from None
    fingerprints = {run["fingerprint"] for _, run in runs}
    if len(fingerprints) != 1:
        raise DriveMRPError(f"the folders come from different configs or sources (fingerprints {sorted(fingerprints)})")
    run = dict(runs[0][1])
    units = run.get("work_units", run["config"]["dataset"]["work_units"])
    records = {}
    for folder, _ in runs:
        for u in range(units):
            record = load_unit(folder, u, run["fingerprint"])
            if record is not None and u not in records:
                records[u] = (folder, record)
    missing = [u for u in range(units) if u not in records]
    if missing:
        raise DriveMRPError(f"units {missing[:10]}{' ...' if len(missing) > 10 else ''} are in none of the folders; "
                            f"finish those shards first")
    run.update(shard_index=0, num_shards=1)
    prepare_out_dir(out_dir, run)
    same_device = {}
    for u, (folder, record) in sorted(records.items()):
        # Hard links where the shard sits on the same file system, copies elsewhere; each folder whole or absent.
        link = same_device.setdefault(folder, os.stat(folder).st_dev == os.stat(out_dir).st_dev)
        for sample in record["samples"]:
            where = str(unit_path(folder, u))
            source = sample_folder(folder, sample["split"], sample["id"], where=where)
            target = sample_folder(out_dir, sample["split"], sample["id"], where=where)
            if source.resolve() != target.resolve() and not target.exists():
                with atomic_directory(target) as tmp:
                    for item in source.iterdir():
                        (os.link if link else shutil.copy2)(item, tmp / item.name)
        atomic_write_text(unit_path(out_dir, u), json.dumps(record, sort_keys=True))
    return assemble_dataset(out_dir, [records[u][1] for u in sorted(records)], run, complete=True)


def summary_lines(summary: dict) -> list[str]:
    counts = summary["counts"]
    width = max(len(n) for n in LABELS_IN_ORDER) + 2
    lines = [f"{'label':<{width}}" + "".join(f"{s:>8}" for s in SPLITS) + f"{'total':>8}"]
    for name in LABELS_IN_ORDER:
        row = [counts[s][name] for s in SPLITS]
        lines.append(f"{name:<{width}}" + "".join(f"{v:>8}" for v in row) + f"{sum(row):>8}")
    totals = [sum(counts[s].values()) for s in SPLITS]
    lines.append(f"{'total':<{width}}" + "".join(f"{v:>8}" for v in totals) + f"{sum(totals):>8}")
    dropped = sorted(summary["dropped"].items(), key=lambda kv: -kv[1])[:6]
    if dropped:
        lines.append("dropped by the rules (most): " + "; ".join(f"{k} {v}" for k, v in dropped))
    if summary["shortfall"]:
        lines.append("short of the quota: " + ", ".join(f"{k} {v}" for k, v in summary["shortfall"].items())
                     + f" (the {summary['scenes_used']} scenes drawn gave no more samples of these labels within "
                       f"dataset.max_samples_per_scene_per_label; more scenes or a higher cap would)")
    lines.append(f"scenes used: {summary['scenes_used']}; errors logged: {summary['errors']} (errors.jsonl)")
    sources = summary.get("caption_sources", {})
    fallbacks = sources.get("template-fallback", 0)
    if fallbacks:
        rewritten = sources.get("llm", 0) + sources.get("llm-cache", 0)
        lines.append(f"caption LLM: {fallbacks} of {fallbacks + rewritten} captions fell back to the template"
                     + (" (every one: is the endpoint reachable?)" if not rewritten else ""))
    if not summary["num_samples"]:
        lines.append("nothing written: no sample could be made (see errors.jsonl)")
    if "seconds" in summary:
        lines.append(f"{summary['samples_written_now']} samples written in {summary['seconds']} s "
                     f"({summary['samples_per_s']} samples/s)")
    return lines
