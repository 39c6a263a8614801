"""Where ``drivemrp synth`` gets its scenes: the procedural stream, or a folder of scene files.

Both split the scene stream into ``work_units`` independent units. Unit ``u``
of the procedural stream takes scenes ``u, u + U, u + 2U ...`` (an unbounded
stream); unit ``u`` of a folder takes a contiguous block of the folder's
scenes (so each file is read about once). A unit depends only on its own
scenes, which is what makes resume and sharding exact.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.run_contract import files_digest
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.scene.model import Scene, SceneMeta
from drivemrp.sim.scene.files import list_scene_files, read_scene_shard, scene_ids_of_files


class ProceduralSource:
    """The built-in procedural scenes, generated on demand (scene ``g`` depends only on seed and ``g``)."""

    name = "procedural"

    def __init__(self, config: ProceduralSceneConfig, seed: int):
        self.config, self.seed = config, seed
        self.image_root: Path | None = None

    def unit_scene_indices(self, unit: int, num_units: int, limit: int) -> Iterator[int]:
        for k in range(limit):
            yield unit + k * num_units

    def scene(self, index: int) -> tuple[Scene, SceneMeta]:
        return generate_scene(self.config, self.seed, index)

    def describe(self) -> dict:
        return {"source": "procedural", "seed": self.seed}


class FolderSource:
    """Scene files (``*.npz``) of a folder, e.g. from ``drivemrp scenes generate`` or a dataset reader.

    Camera image paths in scene metas are relative to ``image_root`` (default: the ``image_root`` that the
    folder's ``manifest.json`` names, as ``scenes export`` writes it, else the folder).
    """

    name = "scenes"

    def __init__(self, folder: str | Path, image_root: str | Path | None = None):
        self.folder = Path(folder)
        self.files = list_scene_files(self.folder)
        if not self.files:
            raise DriveMRPError(f"{self.folder}: no scene files (*.npz)")
        # Refuses ids shared by two files. A file whose header cannot be read (a truncated copy) takes one
        # index whose read fails, so the job logs it in errors.jsonl and goes on with the other files.
        self.counts = [len(ids) or self._unreadable(path)
                       for path, ids in zip(self.files, scene_ids_of_files(self.files, skip_unreadable=True))]
        self.offsets = np.cumsum([0] + self.counts)
        self.image_root = Path(image_root) if image_root else self._manifest_image_root() or self.folder
        self._cached: tuple[int, object] | None = None
        self._digests: dict[str, str] | None = None

    def __getstate__(self) -> dict:
        # Sent once to each synth worker: without the shard last read, which each process caches for itself.
        return {**self.__dict__, "_cached": None}

    @staticmethod
    def _unreadable(path: Path) -> int:
        """1 for a file whose header cannot be read, 0 for a readable file that holds no scene."""
        try:
            scene_ids_of_files([path])
        except DriveMRPError:
            return 1
        return 0

    def _manifest_image_root(self) -> Path | None:
        """The image root an exporter recorded (e.g. nuPlan's sensor_blobs), if any."""
        try:
            root = json.loads((self.folder / "manifest.json").read_text(encoding="utf-8")).get("image_root")
        except (OSError, ValueError, AttributeError):
            return None
        return Path(root) if root else None

    @property
    def num_scenes(self) -> int:
        return int(self.offsets[-1])

    def unit_scene_indices(self, unit: int, num_units: int, limit: int) -> Iterator[int]:
        first = self.num_scenes * unit // num_units
        last = self.num_scenes * (unit + 1) // num_units
        yield from range(first, min(last, first + limit))

    def scene(self, index: int) -> tuple[Scene, SceneMeta]:
        file_index = int(np.searchsorted(self.offsets, index, side="right") - 1)
        if self._cached is None or self._cached[0] != file_index:
            self._cached = (file_index, read_scene_shard(self.files[file_index]))
        return self._cached[1].scene_at_file_index(index - int(self.offsets[file_index]))

    def describe(self) -> dict:
        # Content digests, not just names: a scene file rewritten in place makes another dataset.
        if self._digests is None:
            self._digests = files_digest(self.files)
        return {"source": "scenes", "folder": str(self.folder), "files": self._digests, "num_scenes": self.num_scenes}
