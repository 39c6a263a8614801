"""Atomic file writes: a file exists whole or not at all.

Write to a temporary file in the target's folder, flush and fsync, then
``os.replace`` it into place (atomic on POSIX within one file system).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


@contextlib.contextmanager
def atomic_open_binary(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """Yield a binary file handle whose content replaces ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, 0o666 & ~_current_umask())  # mkstemp makes 0600; files should read like any other
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open_binary(path) as handle:
        handle.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


TEMP_DIR_PREFIX = ".tmp-"


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` that is renamed to ``path`` on success.

    The folder appears whole or not at all: a process killed midway leaves only a
    ``.tmp-*`` folder (see :func:`remove_stale_temp_dirs`). Files inside are not
    fsynced one by one (speed; the rename is what makes a kill safe).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TEMP_DIR_PREFIX}{path.name}.", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_current_umask())
        os.rename(tmp, path)
    except BaseException:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_stale_temp_dirs(folder: str | os.PathLike) -> int:
    """Delete ``.tmp-*`` leftovers of killed writers in ``folder``; returns how many went."""
    import shutil

    folder = Path(folder)
    if not folder.is_dir():
        return 0
    stale = [p for p in folder.iterdir() if p.name.startswith(TEMP_DIR_PREFIX)]
    for p in stale:
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    return len(stale)


def ensure_writable_dir(path: str | os.PathLike, what: str = "output folder") -> bool:
    """Create ``path`` if needed and prove it writable; returns whether it was created here (so a job that
    fails early can remove the empty folder it made). Any OS error is a one-line DriveMRPError."""
    from drivemrp.errors import DriveMRPError

    path = Path(path)
    created = not path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f"{TEMP_DIR_PREFIX}write-probe-{os.getpid()}"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        raise DriveMRPError(f"{path}: {what} not writable: cannot write there ({exc.strerror or exc})") from None
    return created


def remove_if_empty(path: str | os.PathLike) -> None:
    """Remove a folder this job created if it is still empty (after an early error)."""
    with contextlib.suppress(OSError):
        Path(path).rmdir()


def drop_torn_tail(path: str | os.PathLike) -> int:
    """Cut a JSONL file back to its last complete line (a process killed mid-write leaves a torn one, which an
    append would merge into the next record); returns how many bytes went."""
    path = Path(path)
    if not path.is_file():
        return 0
    size = path.stat().st_size
    if size == 0:
        return 0
    with path.open("rb+") as handle:
        handle.seek(max(0, size - 1))
        if handle.read(1) == b"\n":
            return 0
        # Walk back to the last newline; files are appended record by record, so the tail is short.
        block = 1 << 16
        end = size
        keep = 0
        while end > 0:
            start = max(0, end - block)
            handle.seek(start)
            chunk = handle.read(end - start)
            cut = chunk.rfind(b"\n")
            if cut >= 0:
                keep = start + cut + 1
                break
            end = start
        handle.truncate(keep)
        handle.flush()
        os.fsync(handle.fileno())
    return size - keep
