"""The run-folder contract shared by every job that writes a folder or a resumable file.

A job's output carries a record of what decided it (its *fingerprint*): the
config, the identity and content digest of its inputs, the code version where
it matters. A rerun with the same fingerprint resumes; a rerun with another is
refused before any work, with one line naming the keys that differ::

    runs/synth: made by another run (differs in: config.rules.collision_margin_m, inputs.scenes-00000.npz);
    use another --out or remove it

Jobs: ``scenes generate`` / ``scenes export`` (``manifest.json``), ``simulate``
and ``synth`` (``run.json``), ``predict`` (``<predictions>.run.json`` beside
the JSONL file). Settings that only change speed (workers, progress bars) are
left out of fingerprints, so they can change between a run and its resume.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from drivemrp.atomic_io import atomic_write_text
from drivemrp.errors import DriveMRPError

CHUNK_BYTES = 1 << 20
SAMPLED_BYTES = 4 << 20


def file_digest(path: str | Path) -> str:
    """sha256 (hex, 16 characters) of a file's whole content."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()[:16]


def sampled_file_digest(path: str | Path) -> str:
    """A digest of a large input (a nuPlan log DB is GBs) from its size and its first and last 4 MiB: any
    append, truncation or rewrite of the head or tail changes it; an edit only in the middle does not."""
    path = Path(path)
    size = path.stat().st_size
    digest = hashlib.sha256(str(size).encode())
    with path.open("rb") as handle:
        digest.update(handle.read(SAMPLED_BYTES))
        if size > SAMPLED_BYTES:
            handle.seek(max(SAMPLED_BYTES, size - SAMPLED_BYTES))
            digest.update(handle.read(SAMPLED_BYTES))
    return digest.hexdigest()[:16]


def files_digest(paths: Iterable[str | Path], *, sampled: bool = False) -> dict[str, str]:
    """``{file name: digest}`` of input files (names must be unique in the set)."""
    digest = sampled_file_digest if sampled else file_digest
    return {Path(p).name: digest(p) for p in sorted(map(Path, paths))}


def flat_items(tree: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b.c": leaf}`` of nested mappings (lists are leaves)."""
    if isinstance(tree, Mapping) and tree:
        out: dict[str, Any] = {}
        for key, value in tree.items():
            out.update(flat_items(value, f"{prefix}{key}."))
        return out
    return {prefix.rstrip("."): tree}


def differing_keys(old: Mapping, new: Mapping) -> list[str]:
    """Dotted keys whose values differ between two fingerprints (present in one only counts)."""
    a, b = flat_items(old), flat_items(new)
    return sorted(key for key in set(a) | set(b) if a.get(key, _ABSENT) != b.get(key, _ABSENT))


_ABSENT = object()


def describe_keys(keys: list[str], limit: int = 6) -> str:
    shown = ", ".join(keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def claim_run(record_path: str | Path, fingerprint: Mapping, *, owner: str | Path, extra: Mapping | None = None,
              what: str = "run") -> bool:
    """Resume or start the run whose record is ``record_path``.

    Absent: the record ``{"fingerprint": ..., **extra}`` is written (atomically) and False returned. Present
    with the same fingerprint: True (resume). Present with another: :class:`DriveMRPError` naming ``owner``
    and the differing keys. An unreadable record is refused too (it might belong to anything).
    """
    record_path = Path(record_path)
    fingerprint = json.loads(json.dumps(fingerprint, sort_keys=True))  # tuples -> lists, as read back
    if record_path.exists():
        try:
            existing = json.loads(record_path.read_text(encoding="utf-8"))
            old = existing["fingerprint"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise DriveMRPError(f"{record_path}: unreadable run record ({type(exc).__name__}); remove it or use "
                                f"another --out") from None
        changed = differing_keys(old, fingerprint)
        if changed:
            raise DriveMRPError(f"{owner}: made by another {what} (differs in: {describe_keys(changed)}); use "
                                f"another --out or remove it")
        return True
    atomic_write_text(record_path, json.dumps({"fingerprint": fingerprint, **(extra or {})}, indent=2,
                                              sort_keys=True))
    return False
