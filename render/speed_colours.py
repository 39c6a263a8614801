"""The fixed speed colormap shared by the BEV and the front view, and its legend.

Speed maps linearly onto the upper 80 % of OpenCV's PLASMA colormap over
``[0, max_speed_mps]`` (purple slow, yellow fast), the same for every sample of
every dataset, so a model can read acceleration and braking as a change of
colour along the trajectory. No other element of the pictures uses these
colours (:mod:`drivemrp.render.palette`).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from drivemrp.render.palette import SPEED_SCALE_START


@functools.lru_cache(maxsize=1)
def speed_scale_lut() -> np.ndarray:
    """(256, 3) uint8 BGR colours of the speed scale (slow first)."""
    ramp = np.round(np.linspace(SPEED_SCALE_START * 255, 255, 256)).astype(np.uint8).reshape(-1, 1)
    return cv2.applyColorMap(ramp, cv2.COLORMAP_PLASMA).reshape(256, 3)


def speed_colours_bgr(speed_mps: np.ndarray, max_speed_mps: float) -> np.ndarray:
    """BGR colours ``(..., 3)`` uint8 for speeds ``(...)``; speeds outside the range are clipped."""
    index = np.clip(np.nan_to_num(np.asarray(speed_mps, np.float64)) / max_speed_mps, 0.0, 1.0) * 255.0
    return speed_scale_lut()[np.round(index).astype(np.int64)]


def draw_speed_legend(image: np.ndarray, *, max_speed_mps: float, top_left_px: tuple[int, int],
                      size_px: tuple[int, int] = (12, 110), ticks: int = 4) -> None:
    """Draw a vertical colour bar (fast at the top) with tick labels in m/s, in place.

    The bar shrinks to fit small images (at most 40% of the height); below 24 px it is left out.
    """
    x0, y0 = top_left_px
    width, height = size_px
    height = min(height, int(0.4 * image.shape[0]), image.shape[0] - y0 - 2)
    if height < 24 or x0 + width + 20 > image.shape[1]:
        return
    fractions = np.linspace(1.0, 0.0, height)
    bar = speed_colours_bgr(fractions * max_speed_mps, max_speed_mps)[:, None, :]
    image[y0:y0 + height, x0:x0 + width] = np.broadcast_to(bar, (height, width, 3))
    cv2.rectangle(image, (x0 - 1, y0 - 1), (x0 + width, y0 + height), (230, 230, 230), 1, cv2.LINE_AA)
    for k in range(ticks + 1):
        value = max_speed_mps * k / ticks
        y = int(round(y0 + height - 1 - (height - 1) * k / ticks))
        cv2.putText(image, f"{value:.0f}", (x0 + width + 3, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                    (235, 235, 235), 1, cv2.LINE_AA)
    cv2.putText(image, "m/s", (x0 - 2, y0 - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (235, 235, 235), 1, cv2.LINE_AA)
