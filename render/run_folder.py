"""A synth output folder's bookkeeping: ``run.json`` (what made it) and the per-unit records in ``units/``.

A folder belongs to one config, one source and one shard; a rerun with
anything else is refused before any work. Leftover ``.tmp-*`` sample folders
of a killed run are removed when a run starts.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from pathlib import Path

from drivemrp.atomic_io import atomic_write_text, ensure_writable_dir, remove_stale_temp_dirs
from drivemrp.errors import DriveMRPError
from drivemrp.dataset_format import SPLITS, TRAJECTORY_FILE, sample_folder
from drivemrp.run_contract import describe_keys, differing_keys

RUN_FILE = "run.json"
UNITS_DIR = "units"


def unit_path(out_dir: Path, unit: int) -> Path:
    return out_dir / UNITS_DIR / f"unit-{unit:05d}.json"


def load_unit(out_dir: Path, unit: int, fingerprint: str) -> dict | None:
    try:
        record = json.loads(unit_path(out_dir, unit).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if record.get("fingerprint") != fingerprint or record.get("unit") != unit:
        return None
    return record if unit_is_on_disk(out_dir, record) else None


def _decisive(run: dict) -> dict:
    """What the fingerprint covers: the config without the worker count, and the source."""
    config = {k: v for k, v in (run.get("config") or {}).items() if k != "workers"}
    return {"config": config, "source": run.get("source"), "code_version": run.get("code_version")}


def unit_is_on_disk(out_dir: Path, record: dict) -> bool:
    """Every sample folder the unit record lists is still there (one deleted by hand is made again)."""
    where = str(unit_path(out_dir, record["unit"]))
    return all((sample_folder(out_dir, s["split"], s["id"], where=where) / TRAJECTORY_FILE).is_file()
               for s in record["samples"])


@contextlib.contextmanager
def run_folder_lock(out_dir: Path):
    """Hold ``out_dir`` for one run: an exclusive flock on the folder itself (no file added to the dataset; let
    go when the run ends or its process dies), or DriveMRPError when another run holds it. Two runs in one
    folder would each clear the other's half-written samples and log them as errors."""
    ensure_writable_dir(out_dir)
    handle = os.open(out_dir, os.O_RDONLY)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DriveMRPError(f"{out_dir}: another synth run is writing this dataset; wait for it to end, or use "
                                f"another --out") from None
        yield
    finally:
        os.close(handle)


def prepare_out_dir(out_dir: Path, run: dict) -> None:
    ensure_writable_dir(out_dir)
    path = out_dir / RUN_FILE
    if path.exists():
        try:
            existing = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DriveMRPError(f"{path}: unreadable ({exc}); remove it or use another --out") from None
        if existing.get("fingerprint") != run["fingerprint"]:
            changed = differing_keys(_decisive(existing), _decisive(run))
            raise DriveMRPError(f"{out_dir}: holds a dataset of another config or source (differs in: "
                                f"{describe_keys(changed) or 'code version'}); use another --out")
        if (existing.get("shard_index"), existing.get("num_shards")) != (run["shard_index"], run["num_shards"]):
            raise DriveMRPError(f"{out_dir}: holds shard {existing.get('shard_index')}/{existing.get('num_shards')}, "
                                f"not {run['shard_index']}/{run['num_shards']}; use another --out")
    else:   # a resume keeps the record of the run that made the folder (another --workers changes no byte)
        atomic_write_text(path, json.dumps(run, indent=2, sort_keys=True))
    for split in SPLITS:
        remove_stale_temp_dirs(out_dir / split)
