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
from drivemrp.safe_paths import SAFE_NAME_RULE, is_safe_name, is_safe_relative_path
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


class SceneSkippedError(SceneFileError):
    """One scene of a readable file was skipped (its reason is in the message and in ``SceneShard.skipped``)."""


@dataclasses.dataclass(frozen=True)
class SceneShard:
    """The contents of one scene file: the N sound scenes of it and their metas.

    A scene that breaks the contract (a NaN pose, an unsafe id, a duplicate id ...) is left out and listed in
    ``skipped`` with its index in the file and the reason; the rest of the file is kept.
    """

    scenes: Scene                 # batch shape (N,)
    metas: tuple[SceneMeta, ...]
    path: str
    file_indices: tuple[int, ...] = ()   # per kept scene, its index in the file (default: 0..N-1)
    skipped: tuple[dict, ...] = ()       # {"index", "scene_id", "reason"} per scene left out

    def __len__(self) -> int:
        return len(self.metas)

    @property
    def num_in_file(self) -> int:
        return len(self.metas) + len(self.skipped)

    def scene(self, index: int) -> tuple[Scene, SceneMeta]:
        if not 0 <= index < len(self):
            raise SceneFileError(f"{self.path}: scene index {index} out of range (the file holds {len(self)} "
                                 f"sound scenes; indices start at 0)")
        return index_scene(self.scenes, index), self.metas[index]

    def scene_at_file_index(self, file_index: int) -> tuple[Scene, SceneMeta]:
        """Scene number ``file_index`` as stored in the file; :class:`SceneSkippedError` if it was left out."""
        indices = self.file_indices or tuple(range(len(self)))
        if file_index in indices:
            return self.scene(indices.index(file_index))
        for entry in self.skipped:
            if entry["index"] == file_index:
                raise SceneSkippedError(f"{self.path}: scene {file_index} ({entry['scene_id']!r}) skipped: "
                                        f"{entry['reason']}")
        raise SceneFileError(f"{self.path}: scene index {file_index} out of range (the file holds "
                             f"{self.num_in_file})")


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


def _check_zip(path: Path) -> None:
    """A scene file is a zip (.npz); anything else gets this message, not NumPy's advice to allow pickles."""
    if Path(path).is_file() and not zipfile.is_zipfile(path):
        raise SceneFileError(f"{path}: not a scene file (.npz is a zip archive; this file has no zip header)")


def read_scene_shard(path: str | Path, *, validate: bool = True) -> SceneShard:
    """Read a scene file; every problem is a one-line :class:`SceneFileError` naming the file."""
    path = Path(path)
    label = str(path)
    _check_zip(path)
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
    reasons = meta_problems(metas)
    if validate:
        try:
            scenes.validate(source=label)
        except SceneValidationError:
            # One broken scene must not cost the file: validate scene by scene, keep the sound ones.
            for k in range(len(metas)):
                if k not in reasons:
                    try:
                        index_scene(scenes, k).validate(source=f"{label} scene {k} ({metas[k].scene_id})")
                    except SceneValidationError as exc:
                        reasons[k] = f"scene field '{exc.field}': {exc.problem}"
    if not reasons:
        return SceneShard(scenes=scenes, metas=metas, path=label, file_indices=tuple(range(len(metas))))
    keep = [k for k in range(len(metas)) if k not in reasons]
    first = min(reasons)
    if not keep:
        raise SceneFileError(f"{label}: no sound scene in the file (scene {first}, {metas[first].scene_id!r}: "
                             f"{reasons[first]})")
    skipped = tuple({"index": k, "scene_id": metas[k].scene_id, "reason": reasons[k]} for k in sorted(reasons))
    return SceneShard(scenes=index_scene(scenes, np.asarray(keep)), metas=tuple(metas[k] for k in keep),
                      path=label, file_indices=tuple(keep), skipped=skipped)


def meta_problems(metas: Sequence[SceneMeta]) -> dict[int, str]:
    """Per scene index, why its meta cannot be used: an id that is not a safe name (ids become folder names),
    an id seen earlier in the same file, a camera image path that is absolute or climbs out with ``..``."""
    problems: dict[int, str] = {}
    first_index: dict[str, int] = {}
    for k, meta in enumerate(metas):
        if not is_safe_name(meta.scene_id):
            problems[k] = f"scene_id {meta.scene_id!r} is not a safe name (expected {SAFE_NAME_RULE})"
        elif meta.scene_id in first_index:
            problems[k] = f"duplicate scene_id {meta.scene_id!r} (also scene {first_index[meta.scene_id]})"
        elif meta.camera_image_path is not None and not is_safe_relative_path(meta.camera_image_path):
            problems[k] = (f"camera_image_path {meta.camera_image_path!r} must be relative to the image root, "
                           f"without '..'")
        first_index.setdefault(meta.scene_id, k)
    return problems


def scene_ids_of_files(files: Sequence[Path], *, skip_unreadable: bool = False) -> list[list[str]]:
    """The scene ids each file's header lists (no arrays read), refusing an id that two files share: a folder
    is one id space (sample folders are named after scene ids). Typical cause: two exports of one log.
    ``skip_unreadable``: a file whose header cannot be read gets no ids (its reader reports it later)."""
    owner: dict[str, Path] = {}
    ids_per_file = []
    for path in files:
        try:
            _check_zip(path)
            with np.load(path, allow_pickle=False) as archive:
                if HEADER_KEY not in archive.files:
                    raise SceneFileError(f"{path}: not a DriveMRP scene file (no '{HEADER_KEY}' entry)")
                header = _parse_header(archive[HEADER_KEY], str(path))
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, SceneFileError) as exc:
            if skip_unreadable:
                ids_per_file.append([])
                continue
            if isinstance(exc, SceneFileError):
                raise
            raise SceneFileError(f"{path}: unreadable scene file ({type(exc).__name__}: {exc})") from None
        ids = [str(m.get("scene_id")) if isinstance(m, dict) else "" for m in header["scenes"]]
        for scene_id in dict.fromkeys(ids):
            if scene_id in owner:
                raise SceneFileError(f"{path}: scene_id {scene_id!r} is also in {owner[scene_id]}; scene ids must "
                                     f"be unique across a folder (two exports of the same log in one folder?)")
            owner[scene_id] = path
        ids_per_file.append(ids)
    return ids_per_file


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
