"""``drivemrp score``: a planner's candidates (or every scene's logged drive) scored as given, one record each.

Reads the scenes of a folder and a candidate file (:mod:`drivemrp.sim.scoring.candidate_files`), scores every
candidate with :func:`drivemrp.sim.scoring.api.score_trajectories` (batches of scenes, candidates that share a
time grid together) and writes one JSON record per candidate: the label, every flag, a reason per flag, every
rule's values (the ``trajectory.json`` record's ``rules``), feasibility with its reasons and how much of the
horizon was scored. A bad record is one error line (file and line) and the rest is scored. ``render_dir``
also writes the scored candidates as a dataset-layout folder (split ``test``) that ``drivemrp predict`` reads.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_write_text, ensure_writable_dir
from drivemrp.errors import DriveMRPError
from drivemrp.render.sample_record import sample_record
from drivemrp.render.scene_sources import FolderSource
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.files import scene_ids_of_files
from drivemrp.sim.scene.model import stack_scenes
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories, start_offset_m
from drivemrp.sim.scoring.candidate_files import Candidate, read_candidates, to_ego_frame
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.synthesis.config import SimulatorConfig

LOGGED_CANDIDATE = "logged"
_RECORD_KEYS = ("label", "labels", "reasons", "rules", "features")
SCENES_PER_BATCH = 64
# A candidate spans seconds: a pose this far from the ego at t0 is a frame or unit mistake, whatever it scores.
MAX_REACH_M = 10_000.0


@dataclasses.dataclass
class ScoreSummary:
    records: list[dict]
    errors: list[str]
    counts: dict[str, int]
    infeasible: int
    skipped_scenes: dict[str, int]
    out_path: Path

    def table(self) -> str:
        total = len(self.records)
        lines = [f"{'label':<24}{'candidates':>11}{'share':>8}"]
        for name in LABELS_IN_ORDER:
            count = self.counts.get(name, 0)
            lines.append(f"{name:<24}{count:>11}{count / max(total, 1):>8.1%}")
        lines.append(f"{'scored':<24}{total:>11}")
        lines.append(f"{'infeasible':<24}{self.infeasible:>11}")
        if self.skipped_scenes:
            lines.append("not scored (scene skipped): " + ", ".join(f"{k} {v}" for k, v in self.skipped_scenes.items()))
        if self.errors:
            lines.append(f"{len(self.errors)} bad record(s), see {error_path(self.out_path)}")
        return "\n".join(lines)


def error_path(out_path: Path) -> Path:
    return out_path.with_name(out_path.name + ".errors.txt")


def logged_candidates(source: FolderSource) -> list[Candidate]:
    """Every scene's logged future as a candidate: the drive exactly as it was driven (poses and headings)."""
    out = []
    for index in range(source.num_scenes):
        scene, meta = source.scene(index)
        valid = np.asarray(scene.ego.future_valid)
        if not valid.any():
            continue
        last = int(np.flatnonzero(~valid)[0]) if not valid.all() else len(valid)   # the valid prefix
        if last < 2:
            continue
        t = np.asarray(scene.time_s, np.float64)[scene.current_index + 1:][:last]
        out.append(Candidate(scene_id=meta.scene_id, candidate_id=LOGGED_CANDIDATE, t_s=t,
                             x_m=np.asarray(scene.ego.future_x_m, np.float64)[:last],
                             y_m=np.asarray(scene.ego.future_y_m, np.float64)[:last],
                             heading_rad=np.unwrap(np.asarray(scene.ego.future_heading_rad, np.float64)[:last]),
                             speed_mps=None, where=f"{meta.scene_id} (logged future)"))
    return out


def _scored_record(scores, row: int, candidate: Candidate, scene, meta, rules: RulesConfig) -> dict:
    sample = scores.sample(row)
    full = sample_record(f"{candidate.scene_id}-{candidate.candidate_id}", sample, scene, meta, scores.future_time_s,
                         rules, front_view=None)
    horizon = scores.scored_horizon_s(row)
    return {"scene_id": candidate.scene_id, "candidate_id": candidate.candidate_id,
            **{key: full[key] for key in _RECORD_KEYS},
            "feasible": bool(scores.arrays["feasible"][row]),
            "infeasible_reasons": scores.infeasible_reasons(row, rules),
            "scored_horizon_s": round(horizon, 3),
            "horizon_complete": bool(scores.arrays["scored_steps"][row] == len(scores.future_time_s)),
            "trajectory": full["trajectory"]}


def _batches(candidates: list[Candidate]):
    """Candidates grouped by time grid and optional fields, then cut into batches of SCENES_PER_BATCH scenes."""
    groups: dict[tuple, dict[str, list[Candidate]]] = {}
    for candidate in candidates:
        groups.setdefault(candidate.grid_key, {}).setdefault(candidate.scene_id, []).append(candidate)
    for by_scene in groups.values():
        scene_ids = list(by_scene)
        for start in range(0, len(scene_ids), SCENES_PER_BATCH):
            yield {sid: by_scene[sid] for sid in scene_ids[start:start + SCENES_PER_BATCH]}


def _score_batch(batch: dict[str, list[Candidate]], scenes_by_id: dict, config, rules, scoring):
    """Score one batch; returns (candidate, scores, row) triples and the skipped scenes' reasons."""
    ids = list(batch)
    scenes = stack_scenes([scenes_by_id[sid][0] for sid in ids])
    width = max(len(c) for c in batch.values())
    first = next(iter(batch.values()))[0]

    def stacked(name):
        if getattr(first, name) is None:
            return None
        rows = [[getattr(c, name) for c in batch[sid]] + [getattr(batch[sid][0], name)] * (width - len(batch[sid]))
                for sid in ids]   # short scenes padded with their first candidate (dropped below)
        return np.asarray(rows, np.float64)

    given = GivenTrajectories(time_s=first.t_s, x_m=stacked("x_m"), y_m=stacked("y_m"),
                              heading_rad=stacked("heading_rad"), speed_mps=stacked("speed_mps"))
    scores = score_trajectories(scenes, given, rules=rules, config=config, scoring=scoring, scene_ids=ids)
    out, skipped = [], Counter()
    for b, sid in enumerate(ids):
        reason = scores.scene_skip_reasons[b]
        if reason is not None:
            skipped[reason] += len(batch[sid])
            continue
        for n, candidate in enumerate(batch[sid]):
            out.append((candidate, scores, b * width + n))
    return out, skipped


def score_candidates(scenes_dir: str | Path, candidates_path: str | Path | None, out_path: str | Path, *,
                     logged: bool = False, frame: str = "ego", config: SimulatorConfig | None = None,
                     rules: RulesConfig | None = None, scoring: ScoringConfig | None = None, out_format: str = "jsonl",
                     render_dir: str | Path | None = None, synth_config=None, progress: bool = True) -> ScoreSummary:
    """Score a candidate file's trajectories (or, with ``logged``, every scene's logged future) on the scenes of
    ``scenes_dir``; write the records to ``out_path`` and errors beside it. See the module docstring."""
    from tqdm import tqdm

    config, rules, scoring = config or SimulatorConfig(), rules or RulesConfig(), scoring or ScoringConfig()
    if frame not in ("ego", "global"):
        raise DriveMRPError(f"--frame {frame}: expected 'ego' or 'global'")
    if out_format not in ("jsonl", "parquet"):
        raise DriveMRPError(f"--format {out_format}: expected 'jsonl' or 'parquet'")
    out_path = Path(out_path)
    if out_path.is_dir():
        raise DriveMRPError(f"{out_path}: is a folder; --out names the records file (e.g. scores.jsonl)")
    ensure_writable_dir(out_path.parent, "output folder")   # before the work, not after it
    source = FolderSource(scenes_dir)
    index_of = {sid: i for i, sid in enumerate(sid for ids in scene_ids_of_files(source.files) for sid in ids)}
    if logged:
        candidates, errors = logged_candidates(source), []
    elif candidates_path is None:
        raise DriveMRPError("score: give --trajectories FILE or --logged")
    else:
        candidates, errors = read_candidates(candidates_path)
    if not candidates and not errors:
        raise DriveMRPError(f"{scenes_dir}: no scene has a logged future to score" if logged else
                            f"{candidates_path}: holds no candidate; expected one JSON record per line "
                            f"(docs/candidate-format.md)")
    scenes_by_id: dict = {}
    usable = []
    for candidate in candidates:
        if candidate.scene_id not in index_of:
            errors.append(f"{candidate.where}: unknown scene id '{candidate.scene_id}' (not in {scenes_dir})")
            continue
        if candidate.scene_id not in scenes_by_id:
            scenes_by_id[candidate.scene_id] = source.scene(index_of[candidate.scene_id])
        meta = scenes_by_id[candidate.scene_id][1]
        if frame == "global":
            pose = (meta.attributes or {}).get("ego_pose_global")
            if pose is None:
                errors.append(f"{candidate.where}: scene {candidate.scene_id} has no global pose (attribute "
                              f"ego_pose_global; procedural scenes have none); give its candidates in the ego frame")
                continue
            candidate = to_ego_frame(candidate, pose)
        reach = float(np.max(np.hypot(candidate.x_m, candidate.y_m)))
        if reach > MAX_REACH_M:
            errors.append(f"{candidate.where}: a pose {reach:g} m from the ego at t0; a candidate spans seconds "
                          f"(at most {MAX_REACH_M:g} m); wrong frame or unit? (--frame {frame})")
            continue
        offset = start_offset_m(candidate.t_s, candidate.x_m, candidate.y_m)
        if offset > scoring.max_start_offset_m:
            errors.append(f"{candidate.where}: starts {offset:.2f} m from the ego's rear axle at t0 (more than "
                          f"max_start_offset_m={scoring.max_start_offset_m}); wrong frame? (--frame {frame})")
            continue
        usable.append(candidate)
    scored, skipped = [], Counter()
    batches = list(_batches(usable))
    with tqdm(total=len(usable), unit="candidate", desc="score", disable=not progress, dynamic_ncols=True) as bar:
        for batch in batches:
            try:
                rows, batch_skipped = _score_batch(batch, scenes_by_id, config, rules, scoring)
            except DriveMRPError as exc:   # e.g. a grid that ends before the first rules step
                errors.extend(f"{c.where}: {exc}" for cs in batch.values() for c in cs)
                bar.update(sum(len(cs) for cs in batch.values()))
                continue
            skipped.update(batch_skipped)
            scored.extend(rows)
            bar.update(sum(len(cs) for cs in batch.values()))
    order = {(c.scene_id, c.candidate_id): k for k, c in enumerate(usable)}
    scored.sort(key=lambda item: order[(item[0].scene_id, item[0].candidate_id)])
    records = [_scored_record(scores, row, c, *scenes_by_id[c.scene_id], rules) for c, scores, row in scored]
    _write_records(out_path, records, out_format)
    atomic_write_text(error_path(out_path), "".join(e + "\n" for e in errors))
    summary = ScoreSummary(records=records, errors=errors, counts=dict(Counter(r["label"] for r in records)),
                           infeasible=sum(not r["feasible"] for r in records), skipped_scenes=dict(skipped),
                           out_path=out_path)
    if render_dir is not None and scored:
        from drivemrp.render.scored_dataset import write_scored_dataset

        write_scored_dataset(render_dir, scored, scenes_by_id, source, synth_config)
    return summary


def _write_records(out_path: Path, records: list[dict], out_format: str) -> None:
    if out_format == "jsonl":
        atomic_write_text(out_path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
        return
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from drivemrp.atomic_io import atomic_write_bytes

    # Flat columns to filter on, and each whole record as JSON text (nested rule values stay intact).
    table = pa.table({"scene_id": [r["scene_id"] for r in records], "candidate_id": [r["candidate_id"] for r in records],
                      "label": [r["label"] for r in records], "feasible": [r["feasible"] for r in records],
                      **{f"flag_{name}": [r["labels"][name] for r in records] for name in LABELS_IN_ORDER},
                      "reasons": [r["reasons"] for r in records],
                      "record_json": [json.dumps(r, sort_keys=True) for r in records]})
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    atomic_write_bytes(out_path, buffer.getvalue())
