"""``drivemrp dataset audit``: run the probes and statistics on a dataset folder and write ``audit.md``.

Outputs (``<out>``, default ``<dataset>/audit``): ``audit.md`` (the numbers, the targets they are held to,
the plots), ``audit.json``, confusion matrices of both probes, the flag co-occurrence heatmap and one example
sheet per label (``examples_<label>.png``: BEV and front view of a few samples from different scenes).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from drivemrp.atomic_io import atomic_open_binary, atomic_write_text, ensure_writable_dir
from drivemrp.eval.audit.label_facts import collision_recall_by_kind, label_facts
from drivemrp.eval.audit.motion_probe import SCENE_LABELS, run_motion_probe
from drivemrp.eval.audit.picture_stats import colour_separation, picture_stats
from drivemrp.eval.audit.samples import AuditSample, check_pictures, read_metadata, read_samples
from drivemrp.risk_labels import LABELS_IN_ORDER

# What a dataset free of the shortcut and legible to a model shows (the targets; docs/datasets.md, "dataset audit").
TARGETS = {"ego_motion_probe_accuracy_scene_labels": ("<=", 0.45), "pixel_probe_accuracy": (">=", 0.80),
           "pixel_probe_collision_recall": (">=", 0.70), "background_fraction_median": ("<=", 0.5),
           "collision_lateral_share": ("<=", 0.5), "single_flag_share": (">=", 0.7),
           "single_flag_share_min_label": (">=", 0.7)}


def _pixel_probe(samples: list[AuditSample], view: str, minutes: float | None, size_px: int, seed: int,
                 steps: int | None = None) -> dict:
    from drivemrp.eval.audit.pixel_probe import load_pictures, run_pixel_probe

    def paths(s: AuditSample) -> list:
        front = s.front_path if s.has_front_view else None
        return {"bev": [s.bev_path], "front": [front], "both": [s.bev_path, front]}[view]

    train = [s for s in samples if s.split == "train"]
    test = [s for s in samples if s.split != "train"]
    if not train or not test:
        return {"accuracy": None, "reason": "needs samples in train and in val/test"}
    start = time.perf_counter()
    train_x, test_x = load_pictures([paths(s) for s in train], size_px), load_pictures([paths(s) for s in test], size_px)
    load_s = time.perf_counter() - start
    y = {name: k for k, name in enumerate(LABELS_IN_ORDER)}
    result = run_pixel_probe(train_x, np.array([y[s.label] for s in train]), test_x,
                             np.array([y[s.label] for s in test]), minutes=None if steps else minutes,
                             steps=steps, seed=seed)
    # Collision recall over the collisions a picture of t0 can foresee (their label at constant velocity is a
    # collision too): the share of the probe's misses that no picture could have caught is left out.
    predicted = result.pop("predicted")
    foreseeable = [p == y["collision"] for s, p in zip(test, predicted)
                   if s.label == "collision" and s.label_at_constant_velocity == "collision"]
    result["collision_recall_foreseeable"] = float(np.mean(foreseeable)) if foreseeable else None
    # which samples it reads wrong, for a look at them (audit.json), and which collisions
    result["test_predictions"] = {s.sample_id: LABELS_IN_ORDER[p] for s, p in zip(test, predicted)}
    result["collision_recall_by_kind"] = collision_recall_by_kind(test, [LABELS_IN_ORDER[p] for p in predicted])
    return {**result, "view": view, "size_px": size_px, "load_s": round(load_s, 1)}


def _plot_matrix(matrix, rows, columns, title: str, path: Path, *, xlabel: str, ylabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matrix = np.asarray(matrix)
    fig, ax = plt.subplots(figsize=(1.4 + 1.1 * len(columns), 1.2 + 0.8 * len(rows)))
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(columns)), columns, rotation=35, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    for (i, j), value in np.ndenumerate(matrix):
        ax.text(j, i, str(value), ha="center", va="center",
                color="white" if value > matrix.max() / 2 else "black", fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with atomic_open_binary(path) as handle:
        fig.savefig(handle, format="png", dpi=110)
    plt.close(fig)


def _example_sheet(samples: list[AuditSample], label: str, path: Path, per_label: int = 4,
                   tile_height_px: int = 224) -> bool:
    from PIL import Image

    mine, seen = [], set()
    for s in samples:
        scene = s.sample_id.split("--")[0]
        if s.label == label and scene not in seen:
            mine.append(s)
            seen.add(scene)
        if len(mine) == per_label:
            break
    tiles = []
    for s in mine:
        for image_path in (s.bev_path, s.front_path if s.has_front_view else None):
            if image_path is None or not image_path.is_file():
                continue
            with Image.open(image_path) as image:
                image = image.convert("RGB")
                scale = tile_height_px / image.height
                tiles.append(image.resize((max(1, int(image.width * scale)), tile_height_px)))
    if not tiles:
        return False
    sheet = Image.new("RGB", (sum(t.width for t in tiles) + 4 * len(tiles), tile_height_px), (30, 30, 30))
    x = 0
    for tile in tiles:
        sheet.paste(tile, (x, 0))
        x += tile.width + 4
    with atomic_open_binary(path) as handle:
        sheet.save(handle, format="PNG")
    return True


def _summary_keys(result: dict) -> dict:
    pixel = result["pixel_probe"].get(result["pixel_probe_main_view"], {}) if result["pixel_probe"] else {}
    return {"ego_motion_probe_accuracy": result["motion_probe"]["all"]["accuracy"],
            "ego_motion_probe_accuracy_scene_labels": result["motion_probe"]["scene_labels"]["accuracy"],
            "ego_motion_probe_accuracy_lateral_only": result["motion_probe"]["lateral_only"]["accuracy"],
            "pixel_probe_accuracy": pixel.get("accuracy"),
            "pixel_probe_macro_f1": pixel.get("macro_f1"),
            "pixel_probe_collision_recall": (pixel.get("recall") or {}).get("collision"),
            "pixel_probe_collision_recall_foreseeable": pixel.get("collision_recall_foreseeable"),
            "background_fraction_median": result["pictures"]["background_fraction_median"],
            "collision_lateral_share": result["labels"]["collision_lateral_share"],
            "single_flag_share": result["labels"]["single_flag_share"],
            "single_flag_share_min_label": result["labels"]["single_flag_share_min_label"],
            "transplanted_share": result["labels"].get("transplanted_share"),
            "foreseeable_share": result["labels"].get("foreseeable_share"),
            "foreseeable_collision_share": (result["labels"].get("foreseeable_share_per_label") or {}).get("collision"),
            "min_palette_delta_e": result["colour_separation"]["min_delta_e"],
            "num_samples": result["num_samples"]}


def _meets(value, target) -> str:
    if value is None:
        return "not measured"
    op, bound = target
    return "met" if (value <= bound if op == "<=" else value >= bound) else "not met"


def _markdown(result: dict, keys: dict) -> str:
    f = lambda v: "n/a" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))  # noqa: E731
    lines = [f"# Dataset audit: `{result['dataset']}`", "",
             f"{result['num_samples']} samples ({', '.join(f'{k} {v}' for k, v in result['labels']['counts'].items())}); "
             f"{result['seconds']} s on this machine.", "",
             "| measure | value | target | |", "|---|---|---|---|"]
    for key, value in keys.items():
        target = TARGETS.get(key)
        lines.append(f"| {key} | {f(value)} | {target[0] + ' ' + str(target[1]) if target else ''} | "
                     f"{_meets(value, target) if target else ''} |")
    motion = result["motion_probe"]
    lines += ["", "## Shortcut probe (ego motion only)", "",
              "A gradient-boosting classifier on the trajectory alone (waypoints, speeds, differences), trained on "
              "train, scored on val + test. Over the labels that need the scene "
              f"({', '.join(SCENE_LABELS)}; chance about 0.33) it should stay near chance.", "",
              f"- all five labels: accuracy {f(motion['all']['accuracy'])}; recall "
              + ", ".join(f"{k} {v:.2f}" for k, v in (motion['all'].get('recall') or {}).items()),
              f"- scene labels: accuracy {f(motion['scene_labels']['accuracy'])}",
              f"- scene labels from the largest lateral offset alone: accuracy "
              f"{f(motion['lateral_only']['accuracy'])} (what the rules force: an illegal lane change must move "
              "sideways, most collisions may not; the full probe's excess over it is what the paths' shapes give "
              "away)", "",
              "![motion probe confusion](motion_probe_confusion.png)", ""]
    lines += ["## Pixel probe (a small CNN on the pictures)", ""]
    for view, probe in result["pixel_probe"].items():
        if probe.get("accuracy") is None:
            lines.append(f"- {view}: not run ({probe.get('reason', '')})")
            continue
        lines.append(f"- {view} ({probe['size_px']} px, {probe['train_minutes']} min, {probe['epochs']} epochs): "
                     f"accuracy {probe['accuracy']:.3f}, macro F1 {probe['macro_f1']:.3f}; recall "
                     + ", ".join(f"{k} {v:.2f}" for k, v in probe["recall"].items()))
        kinds = probe.get("collision_recall_by_kind") or {}
        if kinds:
            lines.append("  collision recall by kind (test collisions): "
                         + ", ".join(f"{k} {v['recall']:.2f} of {v['samples']}" for k, v in kinds.items()))
        lines.append(f"  ![pixel probe {view}](pixel_probe_{view}_confusion.png)")
    pictures = result["pictures"]
    lines += ["", "## Pictures (BEV)", "",
              f"- background fraction: median {pictures['background_fraction_median']:.2f}, "
              f"90th percentile {pictures['background_fraction_p90']:.2f}",
              f"- path length: median {pictures['path_px_median']:.0f} px; per label "
              + ", ".join(f"{k} {v:.0f}" for k, v in pictures["path_px_median_by_label"].items())
              + f"; under 20 px {pictures['path_under_20px_share']:.1%}",
              f"- paths leaving the frame: {pictures['path_leaves_frame_share']:.1%}",
              f"- palette vs speed scale: smallest CIELAB ΔE {result['colour_separation']['min_delta_e']}", ""]
    labels = result["labels"]
    lines += ["## Labels", "",
              f"- primary label its only flag: {f(labels['single_flag_share'])} of the risky samples; per label "
              + ", ".join(f"{k} {f(v)}" for k, v in labels["single_flag_share_per_label"].items()),
              f"- collisions moving more than 1 m sideways: {f(labels['collision_lateral_share'])}",
              f"- transplanted twins (a path drawn on another scene, labelled here by the rules): "
              f"{f(labels.get('transplanted_share'))} of all samples; per label, by the label the path had where it "
              "was drawn: " + "; ".join(f"{k} {dict(v) or 'none'}" for k, v in (labels.get("transplanted") or {}).items()),
              f"- foreseeable from t0 (the same label with every road user kept at its t0 velocity; the pictures "
              f"show t0 and before, so the rest owe their label to what a road user does later): "
              f"{f(labels.get('foreseeable_share'))} of all samples; per label "
              + ", ".join(f"{k} {f(v)}" for k, v in (labels.get("foreseeable_share_per_label") or {}).items()),
              "",
              "![flag co-occurrence](flag_cooccurrence.png)", "", "| split | " + " | ".join(LABELS_IN_ORDER) + " |",
              "|---|" + "---|" * len(LABELS_IN_ORDER)]
    for split, counts in labels["labels_per_split"].items():
        lines.append(f"| {split} | " + " | ".join(str(counts[n]) for n in LABELS_IN_ORDER) + " |")
    lines += ["", "## Examples", ""] + [f"### {name}\n\n![{name}](examples_{name}.png)\n"
                                        for name in result["example_sheets"]]
    return "\n".join(lines) + "\n"


def run_audit(data_dir: str | Path, out_dir: str | Path | None = None, *, minutes: float = 5.0,
              views: tuple[str, ...] = ("both",), size_px: int = 112, seed: int = 0,
              max_picture_samples: int = 2000, probe_steps: int | None = None) -> dict:
    """Audit ``data_dir``; returns the result (``summary`` holds the headline keys) and writes the report. The
    pixel probe trains for ``minutes`` per view, or for ``probe_steps`` optimiser steps where given."""
    from drivemrp.render import palette
    from drivemrp.render.speed_colours import speed_scale_lut

    start = time.perf_counter()
    data_dir = Path(data_dir)
    out_dir = Path(out_dir) if out_dir else data_dir / "audit"
    samples = read_samples(data_dir)   # the dataset is checked whole before anything is written or trained
    bev_config = read_metadata(data_dir)["config"]["bev"]
    check_pictures(samples)
    ensure_writable_dir(out_dir, "audit folder")
    result = {"dataset": str(data_dir), "num_samples": len(samples),
              "motion_probe": run_motion_probe(samples, seed=seed),
              "labels": label_facts(samples),
              "pictures": picture_stats(samples, bev_config, background_bgr=palette.BACKGROUND,
                                        max_samples=max_picture_samples),
              "colour_separation": colour_separation(palette.palette(), speed_scale_lut()),
              "pixel_probe": {view: _pixel_probe(samples, view, minutes, size_px, seed, probe_steps) for view in views},
              "pixel_probe_main_view": views[-1] if views else None}
    motion = result["motion_probe"]
    for key in ("all", "scene_labels"):
        if motion[key].get("confusion"):
            _plot_matrix(motion[key]["confusion"], motion[key]["labels"], motion[key]["labels"],
                         f"ego-motion probe ({key}): accuracy {motion[key]['accuracy']:.2f}",
                         out_dir / ("motion_probe_confusion.png" if key == "all" else "motion_probe_scene_confusion.png"),
                         xlabel="predicted", ylabel="true")
    for view, probe in result["pixel_probe"].items():
        if probe.get("confusion"):
            _plot_matrix(probe["confusion"], LABELS_IN_ORDER, LABELS_IN_ORDER,
                         f"pixel probe ({view}): accuracy {probe['accuracy']:.2f}",
                         out_dir / f"pixel_probe_{view}_confusion.png", xlabel="predicted", ylabel="true")
    co = result["labels"]["cooccurrence"]
    _plot_matrix(co["matrix"], co["rows_primary"], co["columns_flag"], "flags fired per primary label",
                 out_dir / "flag_cooccurrence.png", xlabel="flag", ylabel="primary label")
    result["example_sheets"] = [name for name in LABELS_IN_ORDER
                                if _example_sheet(samples, name, out_dir / f"examples_{name}.png")]
    result["seconds"] = round(time.perf_counter() - start, 1)
    result["summary"] = _summary_keys(result)
    atomic_write_text(out_dir / "audit.json", json.dumps(result, indent=2, sort_keys=True, default=float))
    atomic_write_text(out_dir / "audit.md", _markdown(result, result["summary"]))
    result["out"] = str(out_dir)
    return result
