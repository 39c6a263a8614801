"""Scored candidates as a dataset-layout folder (``drivemrp score --render OUT``): the DriveMRP-Agent use.

Each scored candidate becomes a sample of split ``test`` (BEV, front view where the scene has a camera or
``front_view.virtual_camera`` gives it one, ``trajectory.json`` with the rules' verdict, ``caption.txt``), drawn by
the same writer as ``synth``, so
``drivemrp predict OUT`` runs a fine-tuned VLM on a planner's candidates as it does on a synthesized test set:
a risk judge beside the planner, whose answers can be checked against the rules.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.errors import DriveMRPError
from drivemrp.render.front_view import with_front_camera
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


class ScoredDatasetWriter:
    """Draws scored candidates as samples as they come (:meth:`add`), then writes the dataset's index
    (:meth:`finish`); only each sample's small result record is held between the two."""

    def __init__(self, out_dir: str | Path, source, synth_config=None):
        from drivemrp.render.sample_writer import init_worker
        from drivemrp.render.synth_config import SynthConfig

        self.config = synth_config or SynthConfig()
        self.out_dir = Path(out_dir)
        self.source = source
        ensure_writable_dir(self.out_dir, what="--render folder")
        init_worker(self.config, str(self.out_dir))
        self.samples: list[dict] = []
        self.errors: list[dict] = []
        self.scene_ids: set[str] = set()

    def add(self, scored: list, scenes_by_id: dict) -> None:
        """``scored``: (candidate, scores, row) triples of :mod:`drivemrp.render.score_job`; ``scenes_by_id``
        holds their scenes as (scene, meta)."""
        from drivemrp.render.sample_writer import SceneTask, render_scene_task

        by_scene: dict[str, list] = {}
        for candidate, scores, row in scored:
            by_scene.setdefault(candidate.scene_id, []).append((candidate, scores, row))
        for scene_id, items in by_scene.items():
            scene, meta = scenes_by_id[scene_id]
            scene = with_front_camera(scene, self.config.front_view)
            self.scene_ids.add(scene_id)
            # One task per time grid: a task's samples share the time axis their poses are drawn on.
            for scores in {id(s): s for _, s, _ in items}.values():
                mine = [(c, r) for c, s, r in items if s is scores]
                task = SceneTask(scene=scene, meta=meta, split=SPLIT,
                                 sample_ids=[scored_sample_id(scene_id, c.candidate_id) for c, _ in mine],
                                 samples=[scores.sample(r) for _, r in mine], future_time_s=scores.future_time_s,
                                 front_view=bool(np.asarray(scene.camera.present)),
                                 image_path=_image_path(self.source, scene, meta))
                for result in render_scene_task(task):
                    (self.errors if "error" in result else self.samples).append(result)

    def finish(self) -> dict:
        from drivemrp.config import config_to_dict
        from drivemrp.render.dataset_assembly import assemble_dataset

        counts = Counter(s["label"] for s in self.samples)
        stats = {"scenes_used": len(self.scene_ids), "generated": dict(counts), "kept_by_rules": dict(counts),
                 "dropped": {}, "selection_rejected": {}, "shortfall": {}}
        run = {"config": config_to_dict(self.config),
               "source": {"source": "scored candidates", "folder": str(self.source.folder)},
               "shard_index": 0, "num_shards": 1}
        if not self.samples and self.errors:
            raise DriveMRPError(f"{self.out_dir}: no scored candidate could be drawn; first error: "
                                f"{self.errors[0]['error']}")
        return assemble_dataset(self.out_dir, [{"samples": self.samples, "errors": self.errors, "stats": stats}], run,
                                complete=True)

