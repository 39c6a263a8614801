"""Scored candidates as a dataset-layout folder (``drivemrp score --render OUT``): the DriveMRP-Agent use.

Each scored candidate becomes a sample of split ``test`` (BEV, front view where the scene has a camera,
``trajectory.json`` with the rules' verdict, ``caption.txt``), drawn by the same writer as ``synth``, so
``drivemrp predict OUT`` runs a fine-tuned VLM on a planner's candidates as it does on a synthesized test set:
a risk judge beside the planner, whose answers can be checked against the rules.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.errors import DriveMRPError
from drivemrp.safe_paths import UnsafePathError, resolve_inside

SPLIT = "test"


def scored_sample_id(scene_id: str, candidate_id: str) -> str:
    return f"{scene_id}--cand-{candidate_id}"


def _image_path(source, scene, meta) -> str | None:
    """The scene's real camera image, if it has one on disk (else the front view is drawn without a photo,
    as synth draws procedural scenes)."""
    if not (bool(np.asarray(scene.camera.present)) and meta.camera_image_path):
        return None
    try:
        path = resolve_inside(Path(source.image_root or "."), meta.camera_image_path, what="camera_image_path",
                              where=f"scene {meta.scene_id}")
    except UnsafePathError:
        return None
    return str(path) if path.is_file() else None


def write_scored_dataset(out_dir: str | Path, scored: list, scenes_by_id: dict, source, synth_config=None) -> dict:
    """Write ``scored`` ((candidate, scores, row) triples of :mod:`drivemrp.render.score_job`) to ``out_dir``."""
    from drivemrp.config import config_to_dict
    from drivemrp.render.dataset_assembly import assemble_dataset
    from drivemrp.render.sample_writer import SceneTask, init_worker, render_scene_task
    from drivemrp.render.synth_config import SynthConfig

    config = synth_config or SynthConfig()
    out_dir = Path(out_dir)
    ensure_writable_dir(out_dir, what="--render folder")
    by_scene: dict[str, list] = {}
    for candidate, scores, row in scored:
        by_scene.setdefault(candidate.scene_id, []).append((candidate, scores, row))
    init_worker(config, str(out_dir))
    samples, errors = [], []
    for scene_id, items in by_scene.items():
        scene, meta = scenes_by_id[scene_id]
        # One task per time grid: a task's samples share the time axis their poses are drawn on.
        for scores in {id(s): s for _, s, _ in items}.values():
            mine = [(c, r) for c, s, r in items if s is scores]
            image = _image_path(source, scene, meta)
            task = SceneTask(scene=scene, meta=meta, split=SPLIT,
                             sample_ids=[scored_sample_id(scene_id, c.candidate_id) for c, _ in mine],
                             samples=[scores.sample(r) for _, r in mine], future_time_s=scores.future_time_s,
                             front_view=bool(np.asarray(scene.camera.present)), image_path=image)
            for result in render_scene_task(task):
                (errors if "error" in result else samples).append(result)
    counts = Counter(s["label"] for s in samples)
    stats = {"scenes_used": len(by_scene), "generated": dict(counts), "kept_by_rules": dict(counts), "dropped": {},
             "selection_rejected": {}, "shortfall": {}}
    run = {"config": config_to_dict(config), "source": {"source": "scored candidates", "folder": str(source.folder)},
           "shard_index": 0, "num_shards": 1}
    if not samples and errors:
        raise DriveMRPError(f"{out_dir}: no scored candidate could be drawn; first error: {errors[0]['error']}")
    return assemble_dataset(out_dir, [{"samples": samples, "errors": errors, "stats": stats}], run, complete=True)
