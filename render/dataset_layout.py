"""The dataset folder's index files: split JSONL (TRL's conversational vision format), the LLaMA-Factory
export, ``metadata.json`` and ``gallery.png``, all built from the per-sample summaries.

A JSONL record::

    {"id": ..., "label": ..., "images": ["train/<id>/bev.png", "train/<id>/front_view.png"],
     "messages": [{"role": "user", "content": [{"type": "image"}, {"type": "image"},
                                                {"type": "text", "text": PROMPT}]},
                  {"role": "assistant", "content": [{"type": "text", "text": caption}]}]}

Image paths are relative to the dataset folder. Everything is sorted by sample
id and written atomically, so the same samples give the same bytes.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_write_bytes, atomic_write_text
from drivemrp.prompts import DEFAULT_HORIZON_S, BevMarks, risk_prompt
from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER
from drivemrp.dataset_format import GALLERY_IMAGE, LLAMAFACTORY_FOLDER, METADATA_FILE, SPLITS, split_index_path

DATASET_FORMAT = "drivemrp-dataset"
DATASET_VERSION = 1

def prompt_for(num_images: int, horizon_s: float = DEFAULT_HORIZON_S, marks: BevMarks = BevMarks()) -> str:
    """The dataset's prompt: BEV and front view, or the BEV alone where a sample has no front view;
    ``marks``: what the BEVs draw beyond the scene and the plan (:meth:`BevMarks.of_config`)."""
    return risk_prompt(bev=True, front_view=num_images >= 2, horizon_s=horizon_s, marks=marks)


def dataset_horizon_s(summaries: list[dict]) -> float:
    """The trajectories' horizon (every sample of a dataset has the same time grid; mixed grids are refused)."""
    horizons = {round(float(s.get("horizon_s", DEFAULT_HORIZON_S)), 3) for s in summaries}
    if len(horizons) > 1:
        from drivemrp.errors import DriveMRPError

        raise DriveMRPError(f"samples with different horizons {sorted(horizons)} s in one dataset: scene files of "
                            f"one run must share the time grid (limits.num_future_steps, limits.dt_s)")
    return horizons.pop() if horizons else DEFAULT_HORIZON_S


def conversation(summary: dict, marks: BevMarks = BevMarks()) -> dict:
    images = summary["images"]
    prompt = prompt_for(len(images), summary.get("horizon_s", DEFAULT_HORIZON_S), marks)
    user = [{"type": "image"} for _ in images] + [{"type": "text", "text": prompt}]
    return {"id": summary["id"], "label": summary["label"], "images": images,
            "messages": [{"role": "user", "content": user},
                         {"role": "assistant", "content": [{"type": "text", "text": summary["caption"]}]}]}


def _jsonl(records) -> str:
    return "".join(json.dumps(r, sort_keys=True, ensure_ascii=False) + "\n" for r in records)


def write_split_files(out_dir: Path, summaries: list[dict], *, marks: BevMarks = BevMarks()) -> None:
    for split in SPLITS:
        mine = [s for s in summaries if s["split"] == split]
        atomic_write_text(split_index_path(out_dir, split), _jsonl(conversation(s, marks) for s in mine))


def write_llamafactory(out_dir: Path, summaries: list[dict], *, marks: BevMarks = BevMarks()) -> None:
    """ShareGPT-style files and ``dataset_info.json``; image paths relative to this folder's parent."""
    folder = out_dir / LLAMAFACTORY_FOLDER
    info = {}
    for split in SPLITS:
        rows = [{"messages": [{"role": "user", "content": "<image>" * len(s["images"])
                               + prompt_for(len(s["images"]), s.get("horizon_s", DEFAULT_HORIZON_S), marks)},
                              {"role": "assistant", "content": s["caption"]}],
                 "images": [f"../{path}" for path in s["images"]], "id": s["id"]}
                for s in summaries if s["split"] == split]
        name = f"drivemrp_{split}"
        atomic_write_text(folder / f"{name}.json", json.dumps(rows, indent=1, ensure_ascii=False))
        info[name] = {"file_name": f"{name}.json", "formatting": "sharegpt",
                      "columns": {"messages": "messages", "images": "images"},
                      "tags": {"role_tag": "role", "content_tag": "content", "user_tag": "user",
                               "assistant_tag": "assistant"}}
    atomic_write_text(folder / "dataset_info.json", json.dumps(info, indent=2, sort_keys=True))


def split_label_counts(summaries: list[dict]) -> dict[str, dict[str, int]]:
    counts = {split: Counter() for split in SPLITS}
    for s in summaries:
        counts[s["split"]][s["label"]] += 1
    return {split: {name: counts[split][name] for name in LABELS_IN_ORDER} for split in SPLITS}


def write_metadata(out_dir: Path, summaries: list[dict], *, config: dict, source: dict, stats: dict,
                   errors: list[dict]) -> dict:
    error_kinds = Counter(e.get("reason") or e.get("error", "").split(":")[0] for e in errors)
    metadata = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "seed": config["seed"], "source": source,
                "num_samples": len(summaries), "counts": split_label_counts(summaries),
                "scenes_per_split": {split: len({s["scene_id"] for s in summaries if s["split"] == split})
                                     for split in SPLITS},
                "samples_without_front_view": sum(1 for s in summaries if len(s["images"]) < 2),
                # where each sample's scene came from (procedural, nuplan, av2, commonroad), per split
                "scene_sources": {split: dict(sorted(Counter(s.get("scene_source", "unknown") for s in summaries
                                                             if s["split"] == split).items())) for split in SPLITS},
                "caption_sources": dict(sorted(Counter(s["caption_source"] for s in summaries).items())),
                "thresholds": config["rules"], "synthesis": stats,
                "errors": {"count": len(errors), "by_kind": dict(sorted(error_kinds.items()))},
                "prompt": prompt_for(2, dataset_horizon_s(summaries), BevMarks.of_config(config)),
                "horizon_s": dataset_horizon_s(summaries), **BevMarks.of_config(config).metadata(),
                "config": config}
    atomic_write_text(out_dir / METADATA_FILE, json.dumps(metadata, indent=2, sort_keys=True))
    return metadata


def _gallery_picks(summaries: list[dict], per_label: int) -> dict[str, list[dict]]:
    """Per label, samples from scenes not shown yet (spread over the id order), so the rows differ."""
    shown, picks = set(), {}
    for name in LABELS_IN_ORDER:
        mine = [s for s in summaries if s["label"] == name]
        step = max(1, len(mine) // (4 * per_label))
        fresh = [s for s in mine[::step] if s["scene_id"] not in shown] or mine
        picks[name] = fresh[:per_label]
        shown.update(s["scene_id"] for s in picks[name])
    return picks


def write_gallery(out_dir: Path, summaries: list[dict], *, per_label: int = 2, tile_height_px: int = 224) -> Path:
    """``gallery.png``: per label, a few samples of different scenes as BEV + front view side by side."""
    import cv2  # here, not at the top: the split files and metadata are written without OpenCV (review export)

    rows = []
    picks = _gallery_picks(summaries, per_label)
    for name in LABELS_IN_ORDER:
        mine = picks[name]
        tiles = []
        for summary in mine:
            for path in summary["images"][:2]:
                image = cv2.imread(str(out_dir / path), cv2.IMREAD_COLOR)
                if image is not None:
                    scale = tile_height_px / image.shape[0]
                    tiles.append(cv2.resize(image, (max(1, int(image.shape[1] * scale)), tile_height_px),
                                            interpolation=cv2.INTER_AREA))
        label_tile = np.full((tile_height_px, 150, 3), 30, np.uint8)
        for line_number, word in enumerate(LABEL_WORDS[name].split()):
            cv2.putText(label_tile, word, (8, tile_height_px // 2 + 24 * line_number), cv2.FONT_HERSHEY_SIMPLEX,
                        0.6, (240, 240, 240), 1, cv2.LINE_AA)
        rows.append(np.hstack([label_tile] + tiles) if tiles else label_tile)
    width = max(r.shape[1] for r in rows)
    grid = np.vstack([np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0))) for r in rows])
    path = out_dir / GALLERY_IMAGE
    ok, data = cv2.imencode(".png", grid)
    if ok:
        atomic_write_bytes(path, data.tobytes())
    return path
