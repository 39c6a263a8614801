"""``drivemrp simulate``: scene files in, synthesized shard files out (resumable, one per scene file).

Each scene file ``X.npz`` becomes ``synth-X.npz`` (see ``synth_io``) in the
output folder. A finished output is kept on a rerun; a scene file that cannot
be read is logged to ``errors.jsonl`` and skipped. Scenes go through the
kernel in fixed-size batches (padded), so one compilation serves the run.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text, ensure_writable_dir
from drivemrp.config import config_to_dict
from drivemrp.errors import DriveMRPError
from drivemrp.run_contract import claim_run, files_digest
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import index_scene
from drivemrp.sim.scene.files import list_scene_files, read_scene_shard, scene_ids_of_files
from drivemrp.sim.synthesis.batch_files import read_synth_batch, write_synth_batch
from drivemrp.sim.synthesis.kernel import SynthBatch, synthesize
from drivemrp.sim.synthesis.config import SimulatorConfig


RUN_FILE = "run.json"


def _merge(batches: list[SynthBatch]) -> SynthBatch:
    import numpy as np

    arrays = {}
    offset = 0
    for batch in batches:
        part = dict(batch.arrays)
        part["scene_index"] = part["scene_index"] + offset
        offset += batch.stats["scenes"]
        for key, value in part.items():
            arrays.setdefault(key, []).append(value)
    stats = _add_stats([b.stats for b in batches])
    return SynthBatch(arrays={k: np.concatenate(v) for k, v in arrays.items()},
                      scene_ids=[sid for b in batches for sid in b.scene_ids],
                      future_time_s=batches[0].future_time_s, stats=stats)


def _add_stats(all_stats: list[dict]) -> dict:
    total: dict = {"scenes": 0, "scenes_skipped": Counter(), "generated": Counter(), "kept": Counter(),
                   "dropped": Counter(), "logged_future": Counter(), "logged_verdicts": []}
    for stats in all_stats:
        total["scenes"] += stats["scenes"]
        for key in ("scenes_skipped", "generated", "kept", "dropped", "logged_future"):
            total[key].update(stats.get(key, {}))
        total["logged_verdicts"].extend(stats.get("logged_verdicts", []))
    return {k: dict(v) if isinstance(v, Counter) else v for k, v in total.items()}


def simulate_folder(scene_dir: str | Path, out_dir: str | Path, config: SimulatorConfig, rules: RulesConfig, *,
                    seed: int, scenes_per_batch: int = 32, devices=None, progress: bool = True) -> dict:
    """Synthesize every scene file of ``scene_dir`` into ``out_dir``; returns the summed stats."""
    out_dir = Path(out_dir)
    ensure_writable_dir(out_dir)
    files = list_scene_files(scene_dir)
    if not files:
        raise DriveMRPError(f"{scene_dir}: no scene files (*.npz); make some with 'drivemrp scenes generate'")
    scene_ids_of_files(files, skip_unreadable=True)  # one id space per folder: refuse ids that two files share
    # What decides the outputs: a folder made with other rules, another seed or other scene files is refused.
    fingerprint = {"job": "simulate", "seed": seed, "scenes_per_batch": scenes_per_batch,
                   "simulator": config_to_dict(config), "rules": config_to_dict(rules),
                   "inputs": files_digest(files)}
    claim_run(out_dir / RUN_FILE, fingerprint, owner=out_dir, what="simulate run",
              extra={"scene_folder": str(Path(scene_dir).resolve())})
    from tqdm import tqdm

    all_stats, kept_files, errors = [], 0, []
    start = time.perf_counter()
    with tqdm(total=len(files), unit="file", desc="simulate", disable=not progress, dynamic_ncols=True) as bar:
        for path in files:
            target = out_dir / f"synth-{path.stem}.npz"
            if target.exists():
                try:
                    all_stats.append(read_synth_batch(target)[0].stats)
                    kept_files += 1
                    bar.update(1)
                    continue
                except DriveMRPError:
                    pass  # unreadable: made again
            try:
                shard = read_scene_shard(path)
            except DriveMRPError as exc:
                errors.append({"file": str(path), "error": str(exc)})
                bar.update(1)
                continue
            for entry in shard.skipped:
                errors.append({"file": str(path), "scene_id": entry["scene_id"], "reason": "scene invalid",
                               "error": entry["reason"]})
            parts = []
            for first in range(0, len(shard), scenes_per_batch):
                chunk = slice(first, min(first + scenes_per_batch, len(shard)))
                ids = [meta.scene_id for meta in shard.metas[chunk]]
                parts.append(synthesize(index_scene(shard.scenes, chunk), config, rules, seed=seed, scene_ids=ids,
                                        devices=devices, pad_to=scenes_per_batch))
            batch = _merge(parts)
            if shard.skipped:
                skipped = Counter(batch.stats.get("scenes_skipped", {}))
                skipped["invalid_scene"] += len(shard.skipped)
                batch.stats["scenes_skipped"] = dict(skipped)
            write_synth_batch(target, batch, extra_header={"scene_file": path.name, "seed": seed,
                                                           "simulator_config": config_to_dict(config),
                                                           "rules": config_to_dict(rules)})
            all_stats.append(batch.stats)
            bar.update(1)
    if errors:
        with (out_dir / "errors.jsonl").open("a", encoding="utf-8") as handle:
            for error in errors:
                handle.write(json.dumps(error) + "\n")
    stats = _add_stats(all_stats) if all_stats else {"scenes": 0}
    stats.update(files=len(files), files_kept=kept_files, files_failed=sum(1 for e in errors if "scene_id" not in e),
                 scenes_invalid=sum(1 for e in errors if "scene_id" in e),
                 seconds=round(time.perf_counter() - start, 2))
    atomic_write_text(out_dir / "synth_stats.json", json.dumps(stats, indent=2, sort_keys=True))
    return stats


def exit_code(stats: dict) -> int:
    """0: every file simulated; 3: some files or scenes failed (logged); 1: nothing could be simulated."""
    if not stats.get("scenes"):
        return 1
    return 3 if stats.get("files_failed") or stats.get("scenes_invalid") else 0


def summary_lines(stats: dict) -> list[str]:
    lines = [f"scenes: {stats.get('scenes', 0)} in {stats.get('files', 0)} files "
             f"({stats.get('files_kept', 0)} already done, {stats.get('files_failed', 0)} unreadable, "
             f"{stats.get('scenes_invalid', 0)} invalid scenes skipped); {stats.get('seconds', 0)} s"]
    if not stats.get("scenes"):
        lines.append("nothing simulated: no scene could be read (see errors.jsonl)")
    if stats.get("scenes_skipped"):
        lines.append("scenes skipped: " + ", ".join(f"{k} {v}" for k, v in sorted(stats["scenes_skipped"].items())))
    generated, kept = stats.get("generated", {}), stats.get("kept", {})
    lines.append(f"{'category':<24}{'generated':>10}{'kept':>10}")
    for name in generated:
        lines.append(f"{name:<24}{generated[name]:>10}{kept.get(name, 0):>10}")
    dropped = sorted(stats.get("dropped", {}).items(), key=lambda kv: -kv[1])[:8]
    if dropped:
        lines.append("most dropped: " + "; ".join(f"{k} {v}" for k, v in dropped))
    logged = stats.get("logged_future") or {}
    if logged.get("scored"):
        labels = ", ".join(f"{k.removeprefix('label ')} {v}" for k, v in sorted(logged.items()) if k.startswith("label "))
        lines.append(f"logged drives scored as driven: {logged['scored']} ({labels}; {logged.get('infeasible', 0)} "
                     f"infeasible); kept as no-risk samples: {logged.get('kept', 0)}")
    return lines


