"""Scene files: shards of scenes as one ``.npz`` each (see ``docs/scene-format.md``).

A shard holds N scenes of equal padding. Every scene array is stored under its
dotted name (``ego.x_m``, ``agents.valid``, ...) with a leading dimension N;
``__header__`` is a UTF-8 JSON document (as a uint8 array) with the format name,
the schema version, the padding limits and one meta record per scene. Files
are read with ``allow_pickle=False`` and written atomically.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_write_bytes
from drivemrp.errors import SceneFileError, SceneValidationError
from drivemrp.sim.scene.model import (KIND_DTYPES, Scene, SceneMeta, index_scene, iter_field_specs, scene_from_flat,
                                scene_to_flat)

FORMAT_NAME = "drivemrp-scenes"
SCENE_SCHEMA_VERSION = 3
READABLE_SCHEMA_VERSIONS = (1, 2, 3)
# Arrays added by later versions (name -> the version that added it), read from older files as zeros
# (all False): version 2 added the ego's logged future, version 3 the drivable-area holes.
_ADDED_LATER = {"ego.future_x_m": 2, "ego.future_y_m": 2, "ego.future_heading_rad": 2, "ego.future_valid": 2,
                "road_map.drivable_is_hole": 3}
HEADER_KEY = "__header__"


@dataclasses.dataclass(frozen=True)
class SceneShard:
    """The contents of one scene file: a batch of N scenes and their metas."""

    scenes: Scene                 # batch shape (N,)
    metas: tuple[SceneMeta, ...]
    path: str

    def __len__(self) -> int:
        return len(self.metas)

    def scene(self, index: int) -> tuple[Scene, SceneMeta]:
        if not -len(self) <= index < len(self):
            raise SceneFileError(f"{self.path}: scene index {index} out of range (the file holds {len(self)})")
        return index_scene(self.scenes, index), self.metas[index]


def write_scene_shard(path: str | Path, scenes: Scene, metas: Sequence[SceneMeta], *,
                      compress: bool = True) -> None:
    """Write a batch of scenes (batch shape ``(N,)``) and N metas to ``path`` atomically."""
    flat = scene_to_flat(scenes)
    num_scenes = len(metas)
    for name, array in flat.items():
        if array.ndim == 0 or array.shape[0] != num_scenes:
            raise ValueError(f"{name}: leading dimension {array.shape[:1]} != number of metas {num_scenes}")
    header = {
        "format": FORMAT_NAME,
        "schema_version": SCENE_SCHEMA_VERSION,
        "num_scenes": num_scenes,
        "scenes": [meta.to_json() for meta in metas],
    }
    flat[HEADER_KEY] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    atomic_write_bytes(path, npz_bytes(flat, compress=compress))


def npz_bytes(arrays: dict[str, np.ndarray], *, compress: bool = True) -> bytes:
    """An ``.npz`` archive that ``np.load`` reads, byte-identical for identical arrays.

    ``np.savez`` stamps each member with the current time; a fixed stamp makes
    reruns and resumed runs produce the same files.
    """
    buffer = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buffer, "w", compression=method, compresslevel=1 if compress else None) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
    return buffer.getvalue()


def _older_file_shape(archive, name: str) -> tuple[int, ...]:
    """The shape of an array a file of an older schema version lacks (see ``_ADDED_LATER``)."""
    if name.startswith("ego.future_"):
        steps = archive["agents.x_m"].shape[-1] - archive["ego.x_m"].shape[-1]
        return archive["ego.x_m"].shape[:1] + (steps,)
    return archive["road_map.drivable_valid"].shape[:2]


def read_scene_shard(path: str | Path, *, validate: bool = True) -> SceneShard:
    """Read a scene file; every problem is a one-line :class:`SceneFileError` naming the file."""
    path = Path(path)
    label = str(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            names = set(archive.files)
            if HEADER_KEY not in names:
                raise SceneFileError(f"{label}: not a DriveMRP scene file (no '{HEADER_KEY}' entry)")
            header = _parse_header(archive[HEADER_KEY], label)
            flat = {}
            for name, (kind, symbols, _) in iter_field_specs():
                if name not in names and header["schema_version"] < _ADDED_LATER.get(name, 0):
                    flat[name] = np.zeros(_older_file_shape(archive, name), dtype=KIND_DTYPES[kind])
                    continue
                if name not in names:
                    raise SceneFileError(f"{label}: missing array '{name}' required by schema "
                                         f"version {SCENE_SCHEMA_VERSION}")
                array = archive[name]
                if array.dtype != KIND_DTYPES[kind]:
                    raise SceneFileError(f"{label}: array '{name}' has dtype {array.dtype}, "
                                         f"expected {np.dtype(KIND_DTYPES[kind]).name}")
                if array.ndim != len(symbols) + 1 or array.shape[0] != header["num_scenes"]:
                    raise SceneFileError(f"{label}: array '{name}' has shape {array.shape}, expected "
                                         f"({header['num_scenes']}, {', '.join(map(str, symbols))})")
                flat[name] = array
    except FileNotFoundError:
        raise SceneFileError(f"{label}: scene file not found") from None
    except IsADirectoryError:
        raise SceneFileError(f"{label}: is a folder, expected a scene file (.npz)") from None
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError) as exc:
        raise SceneFileError(f"{label}: unreadable or truncated scene file ({type(exc).__name__}: {exc})") from None
    try:
        metas = tuple(SceneMeta.from_json(m) for m in header["scenes"])
    except (TypeError, ValueError) as exc:
        raise SceneFileError(f"{label}: bad scene meta in the header ({exc})") from None
    scenes = scene_from_flat(flat)
    if validate:
        try:
            scenes.validate(source=label)
        except SceneValidationError as exc:
            raise SceneFileError(str(exc)) from None
    return SceneShard(scenes=scenes, metas=metas, path=label)


def _parse_header(raw: np.ndarray, label: str) -> dict:
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SceneFileError(f"{label}: corrupt header ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        found = header.get("format") if isinstance(header, dict) else None
        raise SceneFileError(f"{label}: header format is {found!r}, expected '{FORMAT_NAME}'")
    version = header.get("schema_version")
    if version not in READABLE_SCHEMA_VERSIONS:
        readable = ", ".join(map(str, READABLE_SCHEMA_VERSIONS))
        raise SceneFileError(f"{label}: scene schema version {version!r}, this DriveMRP reads versions "
                             f"{readable}; re-export the scenes with this version")
    num = header.get("num_scenes")
    scenes = header.get("scenes")
    if not isinstance(num, int) or num < 1 or not isinstance(scenes, list) or len(scenes) != num:
        raise SceneFileError(f"{label}: header 'num_scenes' / 'scenes' inconsistent")
    return header


def list_scene_files(folder: str | Path) -> list[Path]:
    """The scene files of a folder (``*.npz``), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SceneFileError(f"{folder}: not a folder of scene files")
    return sorted(folder.glob("*.npz"))
