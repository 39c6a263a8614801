"""``drivemrp scenes generate``: write procedural scenes as scene files, in parallel and resumable.

Scene ``i`` of a run always lands in file ``scenes-{i // scenes_per_file:05d}.npz``
and depends only on (seed, i, config), so a rerun skips finished files,
``--shard-index/--num-shards`` split the files between machines (their union
is the single-machine run) and the worker count never changes the output.
A scene that fails is logged to ``errors.jsonl`` and skipped.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import time
import traceback
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp import __version__
from drivemrp.run_contract import claim_run
from drivemrp.config import config_to_dict
from drivemrp.atomic_io import atomic_write_bytes, ensure_writable_dir
from drivemrp.errors import DriveMRPError, SceneFileError
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene, scene_id_for
from drivemrp.sim.scene.model import stack_scenes
from drivemrp.sim.scene.files import HEADER_KEY, _parse_header, write_scene_shard

MANIFEST_NAME = "manifest.json"
ERRORS_NAME = "errors.jsonl"


@dataclasses.dataclass
class GenerationSummary:
    files_written: int = 0
    files_resumed: int = 0
    scenes_written: int = 0
    scenes_failed: int = 0
    layouts: Counter = dataclasses.field(default_factory=Counter)
    seconds: float = 0.0

    @property
    def scenes_per_s(self) -> float:
        return self.scenes_written / self.seconds if self.seconds > 0 else 0.0


def shard_file_name(file_index: int) -> str:
    return f"scenes-{file_index:05d}.npz"


def file_scene_ranges(num_scenes: int, per_file: int) -> list[tuple[int, int]]:
    """``(first, last)`` scene index range of each file of a run."""
    return [(k * per_file, min((k + 1) * per_file, num_scenes)) for k in range(-(-num_scenes // per_file))]


def _file_is_complete(path: Path, expected_scenes: int) -> bool:
    """A finished file: its header reads and names the expected scene count (failed scenes excepted)."""
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as archive:
            header = _parse_header(archive[HEADER_KEY], str(path))
        return 0 < header["num_scenes"] <= expected_scenes
    except (SceneFileError, OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return False  # anything unreadable is generated again


def _write_manifest(out_dir: Path, config: ProceduralSceneConfig, num_scenes: int, seed: int) -> None:
    """The run contract (:mod:`drivemrp.run_contract`): scene ``i`` depends on seed, config and code only."""
    fingerprint = {"source": "procedural", "seed": seed, "num_scenes": num_scenes, "config": config_to_dict(config),
                   "code_version": __version__}
    claim_run(out_dir / MANIFEST_NAME, fingerprint, owner=out_dir, what="scene generation",
              extra={"format": "drivemrp-scene-folder", "source": "procedural", "seed": seed,
                     "num_scenes": num_scenes, "scenes_per_file": config.scenes_per_file})


def _generate_file(task: tuple[ProceduralSceneConfig, int, int, int, str]) -> dict:
    """Worker: generate the scenes of one file and write it. Returns counts and per-scene errors."""
    config, seed, first, last, path = task
    made, errors = [], []
    for index in range(first, last):
        try:
            made.append((index, *generate_scene(config, seed, index)))
        except Exception as exc:  # one bad scene never kills the job: log it and go on
            errors.append(_error_record(seed, index, exc))
    stacked = _validated_stack(made, seed, errors)
    metas = [meta for _, _, meta in made]
    if metas:
        write_scene_shard(path, stacked, metas)
    return {"path": path, "written": len(metas), "errors": errors,
            "layouts": Counter(meta.scenario_type for meta in metas)}


def _error_record(seed: int, index: int, exc: Exception) -> dict:
    return {"scene_id": scene_id_for(seed, index), "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=3)}


def _validated_stack(made: list, seed: int, errors: list[dict]):
    """The scenes of ``made`` (``(index, scene, meta)``, in place: the invalid ones removed and logged in
    ``errors``) stacked. Validated as one batch, which passes exactly when every scene does (each check reads
    entry by entry) and costs a per-scene check's time once, not 250 times; only a failing batch is checked
    scene by scene to find the bad ones."""
    if not made:
        return None
    stacked = stack_scenes([scene for _, scene, _ in made])
    try:
        stacked.validate(source="batch")
        return stacked
    except Exception:  # noqa: BLE001 - which scene failed is found below, one by one
        pass
    good = []
    for index, scene, meta in made:
        try:
            scene.validate(source=scene_id_for(seed, index))
            good.append((index, scene, meta))
        except Exception as exc:  # one bad scene never kills the job: log it and go on
            errors.append(_error_record(seed, index, exc))
    made[:] = good
    return stack_scenes([scene for _, scene, _ in good]) if good else None


def _generate_file_returned(task: tuple[ProceduralSceneConfig, int, int, int, str]) -> dict:
    """``_generate_file`` for ``--ray-output driver``: written in the worker's own temporary folder, the file's
    bytes returned for the driver to write (no shared file system)."""
    import tempfile

    config, seed, first, last, path = task
    with tempfile.TemporaryDirectory(prefix="drivemrp-scenes-") as tmp:
        result = _generate_file((config, seed, first, last, str(Path(tmp) / Path(path).name)))
        written = Path(result["path"])
        result["file_bytes"] = written.read_bytes() if written.is_file() else None
    return {**result, "path": path}


def _start_method() -> str:
    """fork is cheap and safe while this process has started no JAX backend (generation is NumPy only);
    once one runs (a library caller, the tests), forking a multithreaded process can deadlock."""
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized()
    except (ImportError, AttributeError):
        started = True
    return "forkserver" if started else "fork"


def generate_scene_files(config: ProceduralSceneConfig, *, num_scenes: int, seed: int, out_dir: str | Path,
                         workers: int | None = None, shard_index: int = 0, num_shards: int = 1,
                         progress: bool = True, ray=None) -> GenerationSummary:
    """Generate ``num_scenes`` procedural scenes of stream ``seed`` into ``out_dir`` (see module doc)."""
    if num_scenes < 1:
        raise DriveMRPError(f"--num: expected a positive number of scenes, got {num_scenes}")
    if not 0 <= shard_index < num_shards:
        raise DriveMRPError(f"--shard-index {shard_index}: expected 0 <= index < --num-shards ({num_shards})")
    out_dir = Path(out_dir)
    ensure_writable_dir(out_dir, "scene folder")
    _write_manifest(out_dir, config, num_scenes, seed)

    summary = GenerationSummary()
    tasks = []
    ranges = file_scene_ranges(num_scenes, config.scenes_per_file)
    for file_index in range(shard_index, len(ranges), num_shards):
        first, last = ranges[file_index]
        path = out_dir / shard_file_name(file_index)
        if path.exists() and _file_is_complete(path, last - first):
            summary.files_resumed += 1
            continue
        tasks.append((config, seed, first, last, str(path)))

    workers = max(1, min(workers or os.cpu_count() or 1, len(tasks) or 1))
    total = sum(last - first for _, _, first, last, _ in tasks)
    start = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(total=total, unit="scene", desc="scenes", disable=not progress, dynamic_ncols=True)
    errors_path = out_dir / ERRORS_NAME
    try:
        pool = None
        if ray is not None and tasks:   # a RayOptions: the files as Ray tasks (same bytes)
            from drivemrp.ray_tasks import ray_map_unordered

            results = ray_map_unordered(_generate_file_returned if ray.output == "driver" else _generate_file,
                                        tasks, ray)
        elif workers == 1:
            results = map(_generate_file, tasks)
        else:
            pool = multiprocessing.get_context(_start_method()).Pool(workers)
            results = pool.imap_unordered(_generate_file, tasks)
        for result in results:
            if result.get("file_bytes") is not None:
                atomic_write_bytes(result["path"], result["file_bytes"])
            summary.files_written += 1
            summary.scenes_written += result["written"]
            summary.scenes_failed += len(result["errors"])
            summary.layouts.update(result["layouts"])
            if result["errors"]:
                with errors_path.open("a", encoding="utf-8") as handle:
                    for error in result["errors"]:
                        handle.write(json.dumps(error) + "\n")
            bar.update(result["written"] + len(result["errors"]))
        if pool is not None:
            pool.close()
            pool.join()
    finally:
        bar.close()
    summary.seconds = time.perf_counter() - start
    return summary

