"""Picture statistics of the BEV as a model sees it: how much of it is empty background, how long the planned
path is in pixels, how often it leaves the frame, and how far the palette's colours are from the speed scale.

The BEV's frame (scale and where the ego's rear axle sits) comes from each sample's record when it carries one
(``bev_frame``, written by the renderer that fits the view to the scene, read once with the sample), else from
the dataset's config.
"""

from __future__ import annotations

import numpy as np

from drivemrp.eval.audit.samples import AuditSample


def _frame(frame: dict | None, bev_config: dict) -> tuple[float, float, float]:
    """(metres per pixel, ego column, ego row)."""
    if frame:
        return float(frame["metres_per_pixel"]), float(frame["ego_px"][0]), float(frame["ego_px"][1])
    return (float(bev_config["metres_per_pixel"]), bev_config["width_px"] / 2.0,
            bev_config["height_px"] * bev_config["ego_row_fraction"])


def path_pixels(sample: AuditSample, bev_config: dict, width_px: int, height_px: int) -> tuple[float, bool]:
    """(path length in pixels from the rear axle at t0, whether any pose lies outside the image)."""
    mpp, col0, row0 = _frame(sample.bev_frame, bev_config)
    xy = np.vstack([[0.0, 0.0], sample.waypoints_m])
    cols, rows = col0 - xy[:, 1] / mpp, row0 - xy[:, 0] / mpp
    length = float(np.hypot(np.diff(cols), np.diff(rows)).sum())
    outside = bool(((cols < 0) | (cols >= width_px) | (rows < 0) | (rows >= height_px)).any())
    return length, outside


def picture_stats(samples: list[AuditSample], bev_config: dict, *, background_bgr: tuple[int, int, int],
                  max_samples: int = 2000) -> dict:
    """Background fraction, path pixels and frame exits over (up to ``max_samples``, evenly spread) samples."""
    from PIL import Image

    step = max(1, len(samples) // max_samples)
    chosen = samples[::step][:max_samples]
    background_rgb = np.array(background_bgr[::-1], np.uint8)
    fractions, lengths, outside = [], [], []
    for sample in chosen:
        with Image.open(sample.bev_path) as image:
            pixels = np.asarray(image.convert("RGB"))
        fractions.append(float((pixels == background_rgb).all(-1).mean()))
        length, out = path_pixels(sample, bev_config, pixels.shape[1], pixels.shape[0])
        lengths.append(length)
        outside.append(out)
    lengths_by_label: dict[str, list[float]] = {}
    for sample, length in zip(chosen, lengths):
        lengths_by_label.setdefault(sample.label, []).append(length)
    return {"samples_measured": len(chosen),
            "background_fraction_median": float(np.median(fractions)),
            "background_fraction_p90": float(np.percentile(fractions, 90)),
            "path_px_median": float(np.median(lengths)),
            "path_px_median_by_label": {k: float(np.median(v)) for k, v in sorted(lengths_by_label.items())},
            "path_under_20px_share": float(np.mean(np.asarray(lengths) < 20)),
            "path_leaves_frame_share": float(np.mean(outside))}


def colour_separation(palette_bgr: dict[str, tuple[int, int, int]], scale_bgr: np.ndarray) -> dict:
    """The smallest CIELAB distance (CIE76 ΔE, OpenCV's conversion) of each palette colour to the speed scale."""
    import cv2

    def lab(colours) -> np.ndarray:
        array = np.asarray(colours, np.float32).reshape(-1, 1, 3) / 255.0
        return cv2.cvtColor(array, cv2.COLOR_BGR2Lab).reshape(-1, 3)

    scale = lab(scale_bgr)
    names = list(palette_bgr)
    distances = np.linalg.norm(lab([palette_bgr[n] for n in names])[:, None] - scale[None], axis=-1).min(-1)
    per_colour = {name: round(float(d), 1) for name, d in zip(names, distances)}
    return {"min_delta_e": min(per_colour.values()), "per_colour": per_colour}
