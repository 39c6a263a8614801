"""Candidate trajectory files for ``drivemrp score``: JSONL or Parquet, read with one error per bad record.

One candidate per record, fields (``docs/candidate-format.md``):

- ``scene_id`` (str): a scene of the scenes folder; ``candidate_id`` (str or int): unique within its scene;
- ``t_s``: seconds after the scene's t0, strictly increasing, any spacing;
- ``x_m``, ``y_m``: the rear axle at those times;
- optional ``heading_rad`` (else read from the path), ``speed_mps`` (reported as given).

Arrays are lists of one length per record (JSONL; Parquet list columns). Parquet may also be "long": one row
per pose with scalar ``t_s`` / ``x_m`` / ... columns, grouped by (``scene_id``, ``candidate_id``). Poses are
in the scene's ego frame at t0 (x forward, y left) unless the file is read with ``frame="global"``: then in
the source's own frame (AV2 city, nuPlan map UTM), converted with the scene's ``ego_pose_global``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError

REQUIRED = ("scene_id", "candidate_id", "t_s", "x_m", "y_m")
OPTIONAL = ("heading_rad", "speed_mps")
FRAMES = ("ego", "global")


@dataclasses.dataclass
class Candidate:
    """One candidate as read (arrays (T,), float64), and where it came from for messages."""

    scene_id: str
    candidate_id: str
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray | None
    speed_mps: np.ndarray | None
    where: str                     # "FILE:LINE" (JSONL) or "FILE: row group of CANDIDATE" (Parquet)

    @property
    def grid_key(self) -> tuple:
        """Candidates sharing this key score in one batch: the same time grid and the same optional fields."""
        return (tuple(np.round(self.t_s, 6).tolist()), self.heading_rad is not None, self.speed_mps is not None)


# What a candidate can hold: seconds around t0 and metres in any map frame (UTM northings reach 1e7 m). Past
# these a value is a unit or frame mistake, and the float arithmetic of the rules would lose its metres.
MAX_ABS_TIME_S = 3600.0
MAX_ABS_COORDINATE_M = 1e8


def _is_number(value) -> bool:
    """int or float, not bool (JSON true is not 1.0) and not a string ("1.5" is not 1.5)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _array(record: dict, name: str, where: str, length: int | None) -> np.ndarray:
    value = record[name]
    if not isinstance(value, (list, tuple, np.ndarray)) or isinstance(value, str):
        raise DriveMRPError(f"{where}: field '{name}' is {type(value).__name__}; expected a list of numbers")
    kinds_ok = (value.dtype.kind in "iuf") if isinstance(value, np.ndarray) else all(map(_is_number, value))
    if not kinds_ok:
        first = next((v for v in value if not _is_number(v)), None) if not isinstance(value, np.ndarray) else None
        raise DriveMRPError(f"{where}: field '{name}' holds {first!r} ({type(first).__name__}); expected a list of "
                            f"numbers")
    try:
        array = np.asarray(value, np.float64)
    except (TypeError, ValueError, OverflowError):
        raise DriveMRPError(f"{where}: field '{name}' holds a non-number; expected a list of numbers") from None
    if array.ndim != 1:
        raise DriveMRPError(f"{where}: field '{name}' has shape {array.shape}; expected a flat list")
    if length is not None and len(array) != length:
        raise DriveMRPError(f"{where}: field '{name}' has {len(array)} values; t_s has {length}")
    bad = ~np.isfinite(array)
    if bad.any():
        raise DriveMRPError(f"{where}: field '{name}' is not finite at index {int(np.flatnonzero(bad)[0])}")
    limit, unit = (MAX_ABS_TIME_S, "s") if name == "t_s" else (MAX_ABS_COORDINATE_M, "")
    if name in ("t_s", "x_m", "y_m") and (np.abs(array) > limit).any():
        k = int(np.flatnonzero(np.abs(array) > limit)[0])
        raise DriveMRPError(f"{where}: field '{name}' is {array[k]:g} at index {k}; expected at most {limit:g}{unit} "
                            f"in magnitude (a unit or frame mistake?)")
    return array


def candidate_from_record(record, where: str) -> Candidate:
    """Check one record (a dict) and make it a Candidate; DriveMRPError names the field and what was expected."""
    if not isinstance(record, dict):
        raise DriveMRPError(f"{where}: a record is a JSON object; got {type(record).__name__}")
    missing = [name for name in REQUIRED if record.get(name) is None]
    if missing:
        raise DriveMRPError(f"{where}: missing field(s) {missing}; a candidate needs {list(REQUIRED)}")
    unknown = sorted(set(record) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise DriveMRPError(f"{where}: unknown field(s) {unknown}; expected {list(REQUIRED + OPTIONAL)}")
    scene_id, candidate_id = record["scene_id"], record["candidate_id"]
    if not isinstance(scene_id, str) or not scene_id:
        raise DriveMRPError(f"{where}: field 'scene_id' is {scene_id!r}; expected a non-empty string")
    if isinstance(candidate_id, bool) or not isinstance(candidate_id, (str, int)):
        raise DriveMRPError(f"{where}: field 'candidate_id' is {candidate_id!r}; expected a string or an integer")
    t = _array(record, "t_s", where, None)
    if len(t) < 2:
        raise DriveMRPError(f"{where}: field 't_s' has {len(t)} value(s); expected at least 2")
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0])
        raise DriveMRPError(f"{where}: field 't_s' does not increase at index {k + 1} ({t[k]:g} -> {t[k + 1]:g} s)")
    arrays = {name: _array(record, name, where, len(t)) for name in ("x_m", "y_m")}
    optional = {name: (_array(record, name, where, len(t)) if record.get(name) is not None else None)
                for name in OPTIONAL}
    return Candidate(scene_id=scene_id, candidate_id=str(candidate_id), t_s=t, where=where, **arrays, **optional)


def _jsonl_records(path: Path):
    with open(path, "rb") as handle:   # bytes: a line that is not UTF-8 is that line's error, not the file's
        for number, raw in enumerate(handle, 1):
            if not raw.strip():
                continue
            where = f"{path}:{number}"
            try:
                yield json.loads(raw.decode("utf-8")), where
            except UnicodeDecodeError as exc:
                yield DriveMRPError(f"{where}: not UTF-8 ({exc.reason} at byte {exc.start})"), where
            except json.JSONDecodeError as exc:
                yield DriveMRPError(f"{where}: not JSON ({exc.msg} at column {exc.colno})"), where
            except RecursionError:
                yield DriveMRPError(f"{where}: nested too deeply to be a candidate"), where


PARQUET_ROWS_PER_BATCH = 4096


def _parquet_records(path: Path):
    """Wide files (list columns, one candidate a row) are read a batch of rows at a time; long files (one
    pose a row) are read whole, since a candidate's rows may lie anywhere in the file."""
    import pyarrow.parquet as pq
    import pyarrow.types as pat

    try:
        parquet = pq.ParquetFile(path)
        schema = parquet.schema_arrow
    except Exception as exc:  # pyarrow raises its own hierarchy for a damaged file
        raise DriveMRPError(f"{path}: not a readable Parquet file ({exc})") from exc
    missing = [name for name in REQUIRED if name not in schema.names]
    if missing:
        raise DriveMRPError(f"{path}: missing column(s) {missing}; a candidate file needs {list(REQUIRED)}")
    columns = [c for c in schema.names if c in REQUIRED + OPTIONAL]
    unknown = sorted(set(schema.names) - set(columns))
    if unknown:
        raise DriveMRPError(f"{path}: unknown column(s) {unknown}; expected {list(REQUIRED + OPTIONAL)}")
    time_type = schema.field("t_s").type
    try:
        if pat.is_list(time_type) or pat.is_large_list(time_type):
            row = 0
            for batch in parquet.iter_batches(batch_size=PARQUET_ROWS_PER_BATCH, columns=columns):
                data = batch.to_pydict()
                for k in range(batch.num_rows):   # wide: one candidate per row
                    yield {name: data[name][k] for name in columns}, f"{path}: row {row}"
                    row += 1
            return
        data = parquet.read(columns=columns).to_pydict()
    except OSError as exc:   # a row group that cannot be decoded
        raise DriveMRPError(f"{path}: not a readable Parquet file ({exc})") from exc
    groups: dict[tuple, list[int]] = {}     # long: one pose per row, grouped in file order
    for row, key in enumerate(zip(data["scene_id"], data["candidate_id"])):
        groups.setdefault(key, []).append(row)
    for (scene_id, candidate_id), rows in groups.items():
        record = {"scene_id": scene_id, "candidate_id": candidate_id}
        for name in columns:
            if name not in ("scene_id", "candidate_id"):
                values = [data[name][row] for row in rows]
                record[name] = None if all(v is None for v in values) else [
                    math.nan if v is None else v for v in values]
        yield record, f"{path}: rows of scene {scene_id} candidate {candidate_id}"


def iter_candidates(path: str | Path) -> Iterator[Candidate | str]:
    """Each record of a JSONL (``.jsonl``) or Parquet (``.parquet``) file in order, as a Candidate or, for a
    bad record, one line ``FILE:LINE: what is wrong`` (str). A duplicate (scene, candidate) pair is an error on
    its second record. The file is read as it is consumed (long Parquet files excepted), so a file of millions
    of candidates is scored in bounded memory."""
    path = Path(path)
    if not path.is_file():
        raise DriveMRPError(f"{path}: no such candidate file")
    suffix = path.suffix.lower()
    if suffix not in (".jsonl", ".parquet"):
        raise DriveMRPError(f"{path}: unknown candidate file type '{suffix}'; expected .jsonl or .parquet")
    return _checked(_jsonl_records(path) if suffix == ".jsonl" else _parquet_records(path))


def _pair_key(scene_id: str, candidate_id: str) -> bytes:
    """16 bytes standing for a (scene, candidate) pair: what the duplicate check holds per candidate read."""
    return hashlib.blake2b(f"{scene_id}\0{candidate_id}".encode("utf-8", "surrogatepass"), digest_size=16).digest()


def _checked(records):
    seen: dict[bytes, str] = {}
    for record, where in records:
        try:
            if isinstance(record, DriveMRPError):
                raise record
            candidate = candidate_from_record(record, where)
            key = _pair_key(candidate.scene_id, candidate.candidate_id)
            if key in seen:
                raise DriveMRPError(f"{where}: candidate {candidate.candidate_id} of scene {candidate.scene_id} "
                                    f"repeats {seen[key]}")
            seen[key] = where
            yield candidate
        except DriveMRPError as exc:
            yield str(exc)


def read_candidates(path: str | Path) -> tuple[list[Candidate], list[str]]:
    """Every good candidate of a file and one line per bad record (:func:`iter_candidates`, all at once)."""
    candidates, errors = [], []
    for item in iter_candidates(path):
        (errors if isinstance(item, str) else candidates).append(item)
    return candidates, errors


def to_ego_frame(candidate: Candidate, pose: dict) -> Candidate:
    """A global-frame candidate in the ego frame of a scene whose t0 rear-axle pose is ``pose``
    (``{"x_m", "y_m", "heading_rad"}`` in that global frame)."""
    c, s = math.cos(pose["heading_rad"]), math.sin(pose["heading_rad"])
    dx, dy = candidate.x_m - pose["x_m"], candidate.y_m - pose["y_m"]
    heading = None
    if candidate.heading_rad is not None:
        heading = np.unwrap(candidate.heading_rad - pose["heading_rad"])
    return dataclasses.replace(candidate, x_m=c * dx + s * dy, y_m=-s * dx + c * dy, heading_rad=heading)
