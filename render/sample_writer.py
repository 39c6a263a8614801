"""Render and write the samples of one scene (runs in the render worker processes).

For a scene and its chosen samples: the BEV layout and the front view are
drawn once, then per sample the trajectory goes on a copy of each, and the
sample folder (``bev.png``, ``front_view.png``, ``trajectory.json``,
``caption.txt``) is written atomically. A folder that already exists whole
is read back instead of drawn again (resume). Returns one small summary per
sample for the split files, or an error record.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from drivemrp.atomic_io import atomic_directory
from drivemrp.render.bev import RoadUserLayer, draw_trajectory_bev, fit_frame, render_bev_base, road_user_forecast
from drivemrp.render.captions import template_caption
from drivemrp.render.front_view import compose_front_base, draw_trajectory_front, render_front_base
from drivemrp.render.sample_record import sample_record, scene_facts
from drivemrp.render.synth_config import SynthConfig
from drivemrp.sim.scene.model import Scene, SceneMeta
from drivemrp.sim.synthesis.sample_values import SynthSample
from drivemrp.dataset_format import (BEV_IMAGE, CAPTION_FILE, FRONT_VIEW_IMAGE, TRAJECTORY_FILE, plain_image_name,
                                     record_json_text, sample_folder, sample_image_paths)



@dataclasses.dataclass
class SceneTask:
    """One scene's share of the render work."""

    scene: Scene                 # unbatched, NumPy leaves
    meta: SceneMeta
    split: str
    sample_ids: list[str]
    samples: list[SynthSample]   # per sample: the simulator's typed record
    future_time_s: np.ndarray
    front_view: bool             # False: write the samples without a front view (no camera / missing image)
    image_path: str | None       # the real camera image to draw on, if any
    donors: list | None = None   # per sample: the Donor of a transplanted twin (sim/synthesis/transplants), or None
    labels_at_constant_velocity: list | None = None  # per sample: its RiskLabel with road users at their t0 velocity


_STATE: dict = {}


def init_worker(config: SynthConfig, out_dir: str) -> None:
    """Process-pool initializer: the config and output folder every task of a run shares."""
    cv2.setNumThreads(1)  # one process per core already; OpenCV's own threads would only contend
    _STATE.update(config=config, out_dir=Path(out_dir), rewriter=None)
    if config.caption_llm.url:
        from drivemrp.render.caption_llm import CaptionRewriter

        _STATE["rewriter"] = CaptionRewriter(config.caption_llm, Path(out_dir) / "caption_cache")


def _summary(sample_id: str, split: str, meta: SceneMeta, label: str, caption: str, front: bool,
             caption_source: str, horizon_s: float) -> dict:
    images = sample_image_paths(split, sample_id, front)
    return {"id": sample_id, "split": split, "label": label, "scene_id": meta.scene_id, "log_name": meta.log_name,
            "scene_source": meta.source, "images": images, "caption": caption, "caption_source": caption_source,
            "horizon_s": round(float(horizon_s), 3)}


def _read_back(folder: Path, sample_id: str, split: str, meta: SceneMeta, horizon_s: float) -> dict | None:
    """The summary of a sample folder written by an earlier run, or None when it is not whole."""
    try:
        record = json.loads((folder / TRAJECTORY_FILE).read_text(encoding="utf-8"))
        caption = (folder / CAPTION_FILE).read_text(encoding="utf-8")
        front = record.get("front_view") is not None
        if not (folder / BEV_IMAGE).is_file() or (front and not (folder / FRONT_VIEW_IMAGE).is_file()):
            return None
        return _summary(sample_id, split, meta, record["label"], caption, front,
                        record.get("caption_source", "template"), horizon_s)
    except (OSError, ValueError, KeyError):
        return None


def _png(image: np.ndarray, level: int) -> bytes:
    # No per-row prediction filter: our drawings are flat colour areas that zlib compresses as well without
    # one, and choosing a filter per row was most of the encoding time (BEV 3.7 -> 1.4 ms, front view
    # 8.7 -> 3.0 ms at level 1, files no larger; the pixels are the same, PNG is lossless).
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, level,
                                            cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def render_scene_task(task: SceneTask) -> list[dict]:
    """Write every sample of ``task``; returns summaries (``{"id", ...}``) and errors (``{"error", ...}``)."""
    config: SynthConfig = _STATE["config"]
    out_dir: Path = _STATE["out_dir"]
    results, bev_base, front_base, facts, frame, road_users, forecast = [], None, None, None, None, None, None
    scene, meta = task.scene, task.meta
    ego = scene.ego
    donors = task.donors or [None] * len(task.samples)
    foreseen = task.labels_at_constant_velocity or [None] * len(task.samples)
    for sample_id, sample, donor, label_cv in zip(task.sample_ids, task.samples, donors, foreseen):
        folder = sample_folder(out_dir, task.split, sample_id, where=f"scene {meta.scene_id}")
        if folder.is_dir():
            summary = _read_back(folder, sample_id, task.split, meta, float(task.future_time_s[-1]))
            if summary is not None:
                results.append(summary)
                continue
            shutil.rmtree(folder, ignore_errors=True)  # not whole: made again
        try:
            if bev_base is None:
                # One frame per scene, fitted to every path drawn for it (so the base is drawn once).
                frame = fit_frame(config.bev, [np.stack([s.trajectory.x_m, s.trajectory.y_m], -1)
                                               for s in task.samples],
                                  ego_length_m=float(ego.length_m), ego_width_m=float(ego.width_m),
                                  rear_axle_to_center_m=float(ego.rear_axle_to_center_m))
                bev_base = render_bev_base(scene, config.bev, frame)
                road_users = RoadUserLayer.of(scene, config.bev, bev_base, frame)
                forecast = road_user_forecast(scene)
                facts = scene_facts(scene, meta)
                if task.front_view:
                    image = cv2.imread(task.image_path, cv2.IMREAD_COLOR) if task.image_path else None
                    if task.image_path and image is None:
                        raise ValueError(f"{task.image_path}: camera image unreadable")
                    front_base = render_front_base(scene, config.front_view, image)
            bev = bev_base.copy()
            path = sample.trajectory
            draw_trajectory_bev(bev, config.bev, path.x_m, path.y_m, path.heading_rad, path.speed_mps,
                                ego_length_m=float(ego.length_m), ego_width_m=float(ego.width_m),
                                rear_axle_to_center_m=float(ego.rear_axle_to_center_m), time_s=task.future_time_s,
                                frame=frame, road_users=road_users, forecast=forecast)
            front = None
            if front_base is not None:
                front = draw_trajectory_front(front_base, config.front_view, path.x_m, path.y_m, path.heading_rad,
                                              path.speed_mps, ego_width_m=float(ego.width_m),
                                              ego_length_m=float(ego.length_m),
                                              rear_axle_to_center_m=float(ego.rear_axle_to_center_m))
            record = sample_record(sample_id, sample, scene, meta, task.future_time_s, config.rules,
                                   front_view=FRONT_VIEW_IMAGE if front is not None else None, donor=donor,
                                   label_at_constant_velocity=label_cv)
            caption, source = template_caption(record, facts, config.dataset.caption_analysis), "template"
            if _STATE.get("rewriter") is not None:
                caption, source = _STATE["rewriter"].rewrite(sample_id, caption, record["label"])
            record["caption_source"] = source
            record["scene_facts"] = facts  # what the scene description states, for eval's fact score
            record["bev_frame"] = frame.to_json()
            with atomic_directory(folder) as tmp:
                (tmp / BEV_IMAGE).write_bytes(_png(bev, config.dataset.png_compression))
                if front is not None:
                    (tmp / FRONT_VIEW_IMAGE).write_bytes(_png(front, config.dataset.png_compression))
                (tmp / TRAJECTORY_FILE).write_text(record_json_text(record), encoding="utf-8")
                (tmp / CAPTION_FILE).write_text(caption, encoding="utf-8")
                if config.dataset.write_plain_images:
                    (tmp / plain_image_name(BEV_IMAGE)).write_bytes(_png(bev_base, config.dataset.png_compression))
                    if front is not None:
                        (tmp / plain_image_name(FRONT_VIEW_IMAGE)).write_bytes(
                            _png(compose_front_base(front_base), config.dataset.png_compression))
            results.append(_summary(sample_id, task.split, meta, record["label"], caption, front is not None, source,
                                    float(task.future_time_s[-1])))
        except (ValueError, RuntimeError, OSError, KeyError) as exc:
            if isinstance(exc, OSError) and exc.errno in (28, 13, 30):  # ENOSPC, EACCES, EROFS: stop the run
                raise
            results.append({"error": f"{type(exc).__name__}: {exc}", "sample_id": sample_id,
                            "scene_id": meta.scene_id})
    return results
