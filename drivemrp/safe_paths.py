"""Names and paths built from data stay inside their root.

Ids in scene files, split files and prediction files end up in paths (sample
folders, caption-cache files, images). A crafted id such as ``../../x`` or
``/etc/x`` must never reach the file system. Two rules:

- an id is a *safe name*: :data:`SAFE_NAME_PATTERN`, i.e. 1-200 characters of
  ``A-Z a-z 0-9 . _ -``, starting with a letter or digit (so never ``.``,
  ``..``, an absolute path or anything with a separator);
- a relative path read from data (an image path in a split file, a camera
  image in a scene meta) is resolved against its root and must stay inside it
  (symlinks included, since the check is on the resolved path).
"""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

from drivemrp.errors import DriveMRPError

SAFE_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,199}")
SAFE_NAME_RULE = "1-200 characters of A-Z a-z 0-9 . _ -, starting with a letter or digit"


class UnsafePathError(DriveMRPError):
    """A name or relative path from data would leave the folder it belongs to."""


def is_safe_name(name: object) -> bool:
    return isinstance(name, str) and SAFE_NAME_PATTERN.fullmatch(name) is not None


def check_safe_name(name: object, *, what: str, where: str) -> str:
    """``name`` itself if it is a safe name, else :class:`UnsafePathError` naming ``where`` and ``what``."""
    if not is_safe_name(name):
        raise UnsafePathError(f"{where}: {what} {name!r} is not a safe name (expected {SAFE_NAME_RULE})")
    return name


def resolve_inside(root: str | Path, relative: str, *, what: str, where: str) -> Path:
    """``root / relative``, refused unless ``relative`` is relative and the resolved path lies inside ``root``."""
    if not isinstance(relative, str) or not relative or "\x00" in relative:
        raise UnsafePathError(f"{where}: {what} {relative!r} is not a relative path")
    if PurePosixPath(relative).is_absolute() or Path(relative).is_absolute() or "\\" in relative:
        raise UnsafePathError(f"{where}: {what} {relative!r} is absolute; expected a path relative to {root}")
    base = Path(root).resolve()
    target = (base / relative).resolve()
    if target != base and base not in target.parents:
        raise UnsafePathError(f"{where}: {what} {relative!r} leaves {root}; expected a path inside it")
    return target


def is_safe_relative_path(text: object) -> bool:
    """A relative POSIX path naming something below its root: no ``..`` part, no backslash, not absolute, not
    the root itself (``.``)."""
    if not isinstance(text, str) or not text or "\\" in text or "\x00" in text:
        return False
    parts = PurePosixPath(text).parts
    return bool(parts) and not PurePosixPath(text).is_absolute() and ".." not in parts and not Path(text).is_absolute()
