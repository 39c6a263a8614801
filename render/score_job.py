"""``drivemrp score``: a planner's candidates (or every scene's logged drive) scored as given, one record each.

Reads the scenes of a folder and a candidate file (:mod:`drivemrp.sim.scoring.candidate_files`), scores every
candidate with :func:`drivemrp.sim.scoring.api.score_trajectories` (batches of scenes, candidates that share a
time grid together) and writes one JSON record per candidate: the label, every flag, a reason per flag, every
rule's values (the ``trajectory.json`` record's ``rules``), feasibility with its reasons and how much of the
horizon was scored. A bad record is one error line (file and line) and the rest is scored. ``render_dir``
also writes the scored candidates as a dataset-layout folder (split ``test``) that ``drivemrp predict`` reads.

The job streams: candidates are read, scored and written a chunk at a time (records and errors go to
temporary files renamed into place at the end), and only a bounded number of scenes is held, so a file of
millions of candidates runs in the memory of one chunk.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_open_binary, ensure_writable_dir
from drivemrp.errors import DriveMRPError
from drivemrp.render.sample_record import sample_record
from drivemrp.render.scene_sources import FolderSource
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.files import scene_ids_of_files
from drivemrp.sim.scene.model import stack_scenes
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories, start_offset_m
from drivemrp.sim.scoring.candidate_files import Candidate, iter_candidates, to_ego_frame
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.synthesis.config import SimulatorConfig

LOGGED_CANDIDATE = "logged"
_RECORD_KEYS = ("label", "labels", "reasons", "rules", "features")
SCENES_PER_BATCH = 64
CANDIDATES_PER_CHUNK = 4096
SCENES_HELD = 256          # scenes kept read between chunks (candidates usually come grouped by scene)
ERRORS_SHOWN = 100         # error lines kept for the summary; every one is in the errors file
# A candidate spans seconds: a pose this far from the ego at t0 is a frame or unit mistake, whatever it scores.
MAX_REACH_M = 10_000.0


@dataclasses.dataclass
class ScoreSummary:
    """What a score job did. ``errors``: the first ERRORS_SHOWN error lines (all of them in the errors file)."""

    num_scored: int
    num_errors: int
    errors: list[str]
    counts: dict[str, int]
    infeasible: int
    skipped_scenes: dict[str, int]
    out_path: Path

    def table(self) -> str:
        total = self.num_scored
        lines = [f"{'label':<24}{'candidates':>11}{'share':>8}"]
        for name in LABELS_IN_ORDER:
            count = self.counts.get(name, 0)
            lines.append(f"{name:<24}{count:>11}{count / max(total, 1):>8.1%}")
        lines.append(f"{'scored':<24}{total:>11}")
        lines.append(f"{'infeasible':<24}{self.infeasible:>11}")
        if self.skipped_scenes:
            lines.append("not scored (scene skipped): " + ", ".join(f"{k} {v}" for k, v in self.skipped_scenes.items()))
        if self.num_errors:
            lines.append(f"{self.num_errors} bad record(s), see {error_path(self.out_path)}")
        return "\n".join(lines)


def error_path(out_path: Path) -> Path:
    return out_path.with_name(out_path.name + ".errors.txt")


def logged_candidates(source: FolderSource) -> Iterator[Candidate]:
    """Every scene's logged future as a candidate: the drive exactly as it was driven (poses and headings)."""
    for index in range(source.num_scenes):
        scene, meta = source.scene(index)
        valid = np.asarray(scene.ego.future_valid)
        if not valid.any():
            continue
        last = int(np.flatnonzero(~valid)[0]) if not valid.all() else len(valid)   # the valid prefix
        if last < 2:
            continue
        t = np.asarray(scene.time_s, np.float64)[scene.current_index + 1:][:last]
        yield Candidate(scene_id=meta.scene_id, candidate_id=LOGGED_CANDIDATE, t_s=t,
                        x_m=np.asarray(scene.ego.future_x_m, np.float64)[:last],
                        y_m=np.asarray(scene.ego.future_y_m, np.float64)[:last],
                        heading_rad=np.unwrap(np.asarray(scene.ego.future_heading_rad, np.float64)[:last]),
                        speed_mps=None, where=f"{meta.scene_id} (logged future)")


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


def _bucket(count: int) -> int:
    """``count`` rounded up to a power of two: batches of a few shapes share the kernel's compilations."""
    return 1 << max(count - 1, 0).bit_length()


def _score_batch(batch: dict[str, list[Candidate]], scenes_by_id: dict, config, rules, scoring):
    """Score one batch; returns (candidate, scores, row) triples and the skipped scenes' reasons. Scenes and
    candidates per scene are padded to powers of two (repeats of the first, dropped below): a stream of
    batches of every size would otherwise compile the kernel anew for most of them."""
    ids = list(batch)
    padded_ids = ids + [ids[0]] * (_bucket(len(ids)) - len(ids))
    scenes = stack_scenes([scenes_by_id[sid][0] for sid in padded_ids])
    width = _bucket(max(len(c) for c in batch.values()))
    first = next(iter(batch.values()))[0]

    def stacked(name):
        if getattr(first, name) is None:
            return None
        rows = [[getattr(c, name) for c in batch[sid]] + [getattr(batch[sid][0], name)] * (width - len(batch[sid]))
                for sid in padded_ids]
        return np.asarray(rows, np.float64)

    given = GivenTrajectories(time_s=first.t_s, x_m=stacked("x_m"), y_m=stacked("y_m"),
                              heading_rad=stacked("heading_rad"), speed_mps=stacked("speed_mps"))
    scores = score_trajectories(scenes, given, rules=rules, config=config, scoring=scoring, scene_ids=padded_ids)
    out, skipped = [], Counter()
    for b, sid in enumerate(ids):
        reason = scores.scene_skip_reasons[b]
        if reason is not None:
            skipped[reason] += len(batch[sid])
            continue
        for n, candidate in enumerate(batch[sid]):
            out.append((candidate, scores, b * width + n))
    return out, skipped


class _Scenes:
    """The scenes of a folder by id, read on first use; the SCENES_HELD most recently used are kept."""

    def __init__(self, source: FolderSource):
        self.source = source
        self.index_of = {sid: i for i, sid in enumerate(sid for ids in scene_ids_of_files(source.files) for sid in ids)}
        self.get = functools.lru_cache(maxsize=SCENES_HELD)(lambda sid: source.scene(self.index_of[sid]))


def _usable(candidate: Candidate, scenes: _Scenes, *, frame: str, scoring: ScoringConfig, scenes_dir) -> Candidate | str:
    """The candidate in the ego frame, or the line saying why it cannot be scored."""
    if candidate.scene_id not in scenes.index_of:
        return f"{candidate.where}: unknown scene id '{candidate.scene_id}' (not in {scenes_dir})"
    if frame == "global":
        pose = (scenes.get(candidate.scene_id)[1].attributes or {}).get("ego_pose_global")
        if pose is None:
            return (f"{candidate.where}: scene {candidate.scene_id} has no global pose (attribute ego_pose_global; "
                    f"procedural scenes have none); give its candidates in the ego frame")
        candidate = to_ego_frame(candidate, pose)
    reach = float(np.max(np.hypot(candidate.x_m, candidate.y_m)))
    if reach > MAX_REACH_M:
        return (f"{candidate.where}: a pose {reach:g} m from the ego at t0; a candidate spans seconds "
                f"(at most {MAX_REACH_M:g} m); wrong frame or unit? (--frame {frame})")
    offset = start_offset_m(candidate.t_s, candidate.x_m, candidate.y_m)
    if offset > scoring.max_start_offset_m:
        return (f"{candidate.where}: starts {offset:.2f} m from the ego's rear axle at t0 (more than "
                f"max_start_offset_m={scoring.max_start_offset_m}); wrong frame? (--frame {frame})")
    return candidate


def _chunks(items: Iterable, size: int) -> Iterator[list]:
    chunk = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


class _ErrorLog:
    """Error lines to a file as they come; the first ERRORS_SHOWN kept for the summary."""

    def __init__(self, handle):
        self.handle, self.count, self.shown = handle, 0, []

    def add(self, line: str) -> None:
        self.handle.write((line + "\n").encode("utf-8"))
        self.count += 1
        if len(self.shown) < ERRORS_SHOWN:
            self.shown.append(line)


def _records_table(records: list[dict]):
    """Records as a Parquet table: flat columns to filter on, and each whole record as JSON text (nested rule
    values stay intact). The schema is fixed, so an empty table has the same columns."""
    import pyarrow as pa

    flags = {f"flag_{name}": pa.bool_() for name in LABELS_IN_ORDER}
    schema = pa.schema({"scene_id": pa.string(), "candidate_id": pa.string(), "label": pa.string(),
                        "feasible": pa.bool_(), **flags, "reasons": pa.list_(pa.string()),
                        "record_json": pa.string()})
    columns = {"scene_id": [r["scene_id"] for r in records], "candidate_id": [r["candidate_id"] for r in records],
               "label": [r["label"] for r in records], "feasible": [r["feasible"] for r in records],
               **{f"flag_{name}": [r["labels"][name] for r in records] for name in LABELS_IN_ORDER},
               "reasons": [r["reasons"] for r in records],
               "record_json": [json.dumps(r, sort_keys=True) for r in records]}
    return pa.table(columns, schema=schema)


class _RecordWriter:
    """Records appended as JSONL lines, or as Parquet row groups (:func:`_records_table`)."""

    def __init__(self, handle, out_format: str):
        self.handle, self.out_format, self.parquet = handle, out_format, None

    def write(self, records: list[dict]) -> None:
        if not records:
            return
        if self.out_format == "jsonl":
            self.handle.write("".join(json.dumps(r, sort_keys=True) + "\n" for r in records).encode("utf-8"))
            return
        import pyarrow.parquet as pq

        table = _records_table(records)
        if self.parquet is None:
            self.parquet = pq.ParquetWriter(self.handle, table.schema)
        self.parquet.write_table(table)

    def close(self) -> None:
        if self.out_format != "parquet":
            return
        import pyarrow.parquet as pq

        if self.parquet is None:   # no record: still a readable file, with the columns
            pq.write_table(_records_table([]), self.handle)
        else:
            self.parquet.close()


def _check_arguments(frame: str, out_format: str, out_path: Path, logged: bool, candidates_path) -> None:
    if frame not in ("ego", "global"):
        raise DriveMRPError(f"--frame {frame}: expected 'ego' or 'global'")
    if out_format not in ("jsonl", "parquet"):
        raise DriveMRPError(f"--format {out_format}: expected 'jsonl' or 'parquet'")
    if out_path.is_dir():
        raise DriveMRPError(f"{out_path}: is a folder; --out names the records file (e.g. scores.jsonl)")
    if not logged and candidates_path is None:
        raise DriveMRPError("score: give --trajectories FILE or --logged")
    ensure_writable_dir(out_path.parent, "output folder")   # before the work, not after it


@dataclasses.dataclass
class _Tally:
    read: int = 0
    scored: int = 0
    infeasible: int = 0
    counts: Counter = dataclasses.field(default_factory=Counter)
    skipped: Counter = dataclasses.field(default_factory=Counter)


def _score_chunk(chunk: list, scenes: _Scenes, errors: _ErrorLog, *, frame, config, rules, scoring, scenes_dir):
    """One chunk of read items -> its (candidate, scores, row) triples in input order, and skipped counts."""
    usable = []
    for item in chunk:
        item = item if isinstance(item, str) else _usable(item, scenes, frame=frame, scoring=scoring,
                                                          scenes_dir=scenes_dir)
        if isinstance(item, str):
            errors.add(item)
        else:
            usable.append(item)
    scored, skipped = [], Counter()
    held = {sid: scenes.get(sid) for sid in {c.scene_id for c in usable}}
    for batch in _batches(usable):
        try:
            rows, batch_skipped = _score_batch(batch, held, config, rules, scoring)
        except DriveMRPError as exc:   # e.g. a grid that ends before the first rules step
            for cs in batch.values():
                for c in cs:
                    errors.add(f"{c.where}: {exc}")
            continue
        skipped.update(batch_skipped)
        scored.extend(rows)
    order = {id(c): k for k, c in enumerate(usable)}
    scored.sort(key=lambda item: order[id(item[0])])
    return scored, skipped, held


def score_candidates(scenes_dir: str | Path, candidates_path: str | Path | None, out_path: str | Path, *,
                     logged: bool = False, frame: str = "ego", config: SimulatorConfig | None = None,
                     rules: RulesConfig | None = None, scoring: ScoringConfig | None = None, out_format: str = "jsonl",
                     render_dir: str | Path | None = None, synth_config=None, progress: bool = True) -> ScoreSummary:
    """Score a candidate file's trajectories (or, with ``logged``, every scene's logged future) on the scenes of
    ``scenes_dir``; write the records to ``out_path`` and errors beside it. See the module docstring."""
    from tqdm import tqdm

    config, rules, scoring = config or SimulatorConfig(), rules or RulesConfig(), scoring or ScoringConfig()
    out_path = Path(out_path)
    _check_arguments(frame, out_format, out_path, logged, candidates_path)
    source = FolderSource(scenes_dir)
    scenes = _Scenes(source)
    stream = logged_candidates(source) if logged else iter_candidates(candidates_path)
    tally, renderer = _Tally(), None
    settings = {"frame": frame, "config": config, "rules": rules, "scoring": scoring, "scenes_dir": scenes_dir}
    with contextlib.ExitStack() as stack:
        records = _RecordWriter(stack.enter_context(atomic_open_binary(out_path)), out_format)
        errors = _ErrorLog(stack.enter_context(atomic_open_binary(error_path(out_path))))
        bar = stack.enter_context(tqdm(unit="candidate", desc="score", disable=not progress, dynamic_ncols=True))
        for chunk in _chunks(stream, CANDIDATES_PER_CHUNK):
            scored, skipped, held = _score_chunk(chunk, scenes, errors, **settings)
            chunk_records = [_scored_record(scores, row, c, *held[c.scene_id], rules) for c, scores, row in scored]
            records.write(chunk_records)
            tally.read += len(chunk)
            tally.scored += len(chunk_records)
            tally.skipped.update(skipped)
            tally.counts.update(r["label"] for r in chunk_records)
            tally.infeasible += sum(not r["feasible"] for r in chunk_records)
            if render_dir is not None and scored:
                from drivemrp.render.scored_dataset import ScoredDatasetWriter

                renderer = renderer or ScoredDatasetWriter(render_dir, source, synth_config)
                renderer.add(scored, held)
            bar.update(len(chunk))
        if not tally.read:   # raised inside: neither file is written
            raise DriveMRPError(f"{scenes_dir}: no scene has a logged future to score" if logged else
                                f"{candidates_path}: holds no candidate; expected one JSON record per line "
                                f"(docs/candidate-format.md)")
        records.close()
    if renderer is not None:
        renderer.finish()
    return ScoreSummary(num_scored=tally.scored, num_errors=errors.count, errors=errors.shown,
                        counts=dict(tally.counts), infeasible=tally.infeasible, skipped_scenes=dict(tally.skipped),
                        out_path=out_path)

