"""The dataset folder -> ``datasets.Dataset`` rows for training and prediction.

A row: ``id``, ``label``, ``images`` (the image files, decoded lazily by
``datasets.Image``) and ``messages`` (user: one ``{"type": "image"}`` per
image, then the prompt; assistant: the caption, for training). The input
switches are the paper's ablations: the BEV on/off, the front view on/off,
and the trajectory as the drawing in the images or as numeric waypoints in
the prompt (then the images are the trajectory-free ``*_plain.png`` that
``synth --set dataset.write_plain_images=true`` writes).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Literal

from drivemrp.config import setting
from drivemrp.dataset_format import (BEV_IMAGE, FRONT_VIEW_IMAGE, METADATA_FILE, TRAJECTORY_FILE, dataset_file,
                                     iter_jsonl_records,
                                     plain_image_name, sample_folder, split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.prompts import DEFAULT_HORIZON_S, BevMarks, risk_prompt
from drivemrp.vlm.answer_mix import training_answer
from drivemrp.vlm.sentence_dropout import drop_sentences


@dataclasses.dataclass(frozen=True)
class InputConfig:
    bev: bool = setting(True, doc="give the model the BEV layout")
    front_view: bool = setting(True, doc="give the model the front view")
    trajectory: Literal["drawing", "waypoints"] = setting(
        "drawing", doc="the trajectory drawn in the images, or as numbers in the prompt (trajectory-free images)")
    waypoint_every: int = setting(5, min=1, max=30, doc="waypoints mode: every n-th of the 30 poses (5 = 0.5 s)")
    front_view_projection: bool = setting(True, doc="drawing mode: the trajectory projected into the front view "
                                                    "(false: the trajectory-free front view, the BEV still drawn)")

    def __post_init__(self):
        if not (self.bev or self.front_view or self.trajectory == "waypoints"):
            raise ValueError("bev and front_view are both off and the trajectory is drawn: the model would see "
                             "no trajectory at all")
        if self.trajectory == "drawing" and not self.bev and not self.front_view_projection:
            raise ValueError("front_view_projection is off and there is no BEV: the model would see no trajectory "
                             "at all")


def _metadata_value(data_dir: Path, key: str):
    try:
        return json.loads((data_dir / METADATA_FILE).read_text(encoding="utf-8")).get(key)
    except (OSError, ValueError, AttributeError):
        return None


def dataset_horizon_s(data_dir: Path) -> float:
    """The dataset's trajectory horizon from ``metadata.json`` (datasets made before it was recorded: 3 s)."""
    value = _metadata_value(data_dir, "horizon_s")
    return float(value) if isinstance(value, (int, float)) and value > 0 else DEFAULT_HORIZON_S


def dataset_bev_marks(data_dir: Path) -> BevMarks:
    """What the dataset's BEVs draw beyond the scene and the plan (``metadata.json``; older datasets: nothing)."""
    return BevMarks.of_metadata({key: _metadata_value(data_dir, key) for key in BevMarks().metadata()})


def _waypoints_text(folder: Path, every: int) -> str:
    try:
        record = json.loads((folder / TRAJECTORY_FILE).read_text(encoding="utf-8"))
        trajectory = record["trajectory"]
        points = zip(trajectory["t_s"], trajectory["waypoints_m"], trajectory["speed_mps"])
    except (OSError, ValueError, KeyError) as exc:
        raise DriveMRPError(f"{folder / TRAJECTORY_FILE}: cannot read the waypoints ({exc})") from None
    rows = [f"({t:.1f}, {xy[0]:.1f}, {xy[1]:.1f}, {v:.1f})" for k, (t, xy, v) in enumerate(points)
            if (k + 1) % every == 0]
    return ", ".join(rows)


def _pick_images(data_dir: Path, images: list[str], inputs: InputConfig, where: str) -> tuple[list[str], bool]:
    """The image paths to feed and whether a front view is among them."""
    if not isinstance(images, list) or not all(isinstance(p, str) for p in images):
        raise DriveMRPError(f"{where}: 'images' must be a list of paths relative to {data_dir}")
    bev = [p for p in images if p.endswith("/" + BEV_IMAGE)]
    front = [p for p in images if p.endswith("/" + FRONT_VIEW_IMAGE)]
    chosen = (bev if inputs.bev else []) + (front if inputs.front_view else [])
    if inputs.trajectory == "drawing" and not inputs.front_view_projection:
        chosen = [p.removesuffix(FRONT_VIEW_IMAGE) + plain_image_name(FRONT_VIEW_IMAGE)
                  if p.endswith("/" + FRONT_VIEW_IMAGE) else p for p in chosen]
    if inputs.trajectory == "waypoints":
        chosen = [p.removesuffix(name) + plain_image_name(name) for p in chosen
                  for name in (BEV_IMAGE, FRONT_VIEW_IMAGE) if p.endswith("/" + name)]
    resolved = []
    for path in chosen:
        # Absolute paths and ../ are refused: a split file may only point at images of its own dataset.
        full = dataset_file(data_dir, path, what="image", where=where)
        if not full.is_file():
            plain = inputs.trajectory == "waypoints" or not inputs.front_view_projection
            hint = (" (trajectory-free images: make the dataset with 'drivemrp synth --set "
                    "dataset.write_plain_images=true')" if plain else "")
            raise DriveMRPError(f"{where}: image {path} not found under {data_dir}{hint}")
        resolved.append(str(full))
    return resolved, bool(front and inputs.front_view)


def read_split_rows(data_dir: str | Path, split: str, inputs: InputConfig, *, with_answer: bool = True,
                    max_samples: int | None = None, risk_only_share: float = 0.0, sentence_dropout: float = 0.0,
                    seed: int = 0) -> list[dict]:
    """Plain dict rows of ``<data_dir>/<split>.jsonl`` (see the module docstring); ``risk_only_share`` of the
    answers cut to their risk section (:mod:`drivemrp.vlm.answer_mix`), and each sentence before the risk section
    of the others left out with probability ``sentence_dropout`` (:mod:`drivemrp.vlm.sentence_dropout`), both
    chosen with ``seed``."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DriveMRPError(f"{data_dir}: dataset folder not found (make one with 'drivemrp synth')")
    try:
        path = split_index_path(data_dir, split)
    except ValueError as exc:
        raise DriveMRPError(f"{data_dir}: {exc}") from None
    if not path.is_file():
        raise DriveMRPError(f"{path}: split file not found")
    horizon_s, marks = dataset_horizon_s(data_dir), dataset_bev_marks(data_dir)
    rows = []
    for number, record in iter_jsonl_records(path):
        if max_samples is not None and len(rows) >= max_samples:
            break
        where = f"{path}:{number}"
        try:
            sample_id, images, messages = record["id"], record["images"], record["messages"]
            caption = messages[1]["content"][0]["text"]
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise DriveMRPError(f"{where}: not a DriveMRP dataset record ({type(exc).__name__}: {exc})") from None
        folder = sample_folder(data_dir, split, sample_id, where=where)
        chosen, has_front = _pick_images(data_dir, images, inputs, where)
        waypoints = (_waypoints_text(folder, inputs.waypoint_every) if inputs.trajectory == "waypoints" else None)
        prompt = risk_prompt(bev=inputs.bev, front_view=has_front, waypoints_text=waypoints, horizon_s=horizon_s,
                             front_view_projection=inputs.front_view_projection, marks=marks)
        user = [{"type": "image"} for _ in chosen] + [{"type": "text", "text": prompt}]
        conversation = [{"role": "user", "content": user}]
        if with_answer:
            answer = drop_sentences(training_answer(sample_id, caption, risk_only_share, seed), sample_id,
                                    sentence_dropout, seed)
            conversation.append({"role": "assistant", "content": [{"type": "text", "text": answer}]})
        rows.append({"id": sample_id, "label": record.get("label"), "images": chosen, "messages": conversation})
    return rows


def load_split_dataset(data_dir: str | Path, split: str, inputs: InputConfig, *, with_answer: bool = True,
                       max_samples: int | None = None, risk_only_share: float = 0.0, sentence_dropout: float = 0.0,
                       seed: int = 0):
    """``datasets.Dataset`` of a split, images decoded lazily (``risk_only_share``, ``sentence_dropout``: see
    :func:`read_split_rows`)."""
    import datasets

    rows = read_split_rows(data_dir, split, inputs, with_answer=with_answer, max_samples=max_samples,
                           risk_only_share=risk_only_share, sentence_dropout=sentence_dropout, seed=seed)
    if not rows:
        raise DriveMRPError(f"{Path(data_dir) / (split + '.jsonl')}: the split is empty")
    dataset = datasets.Dataset.from_list(rows)
    return dataset.cast_column("images", datasets.Sequence(datasets.Image()))
