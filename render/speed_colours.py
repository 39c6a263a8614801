"""The fixed speed colormap shared by the BEV and the front view, and its legend.

Speed maps onto the upper 80 % of OpenCV's PLASMA colormap over
``[0, max_speed_mps]`` (purple slow, yellow fast), the same for every sample of
every dataset, so a model can read acceleration and braking as a change of
colour along the trajectory. The default ``sqrt`` scale puts the colour at
``sqrt(speed / max_speed_mps)``: half the colours go to the slowest quarter of
the range, where a calm crawl and a hard stop otherwise share one purple (0 and
2 m/s are 17 steps of 256 apart on the linear scale, 66 on this one). No other
element of the pictures uses these colours (:mod:`drivemrp.render.palette`).
"""

from __future__ import annotations

import functools
import typing

import cv2
import numpy as np

from drivemrp.render.palette import SPEED_SCALE_START
from drivemrp.render.render_config import SpeedScale


@functools.lru_cache(maxsize=1)
def speed_scale_lut() -> np.ndarray:
    """(256, 3) uint8 BGR colours of the speed scale (slow first)."""
    ramp = np.round(np.linspace(SPEED_SCALE_START * 255, 255, 256)).astype(np.uint8).reshape(-1, 1)
    return cv2.applyColorMap(ramp, cv2.COLORMAP_PLASMA).reshape(256, 3)


SPEED_SCALES = typing.get_args(SpeedScale)


def speed_fraction(speed_mps: np.ndarray, max_speed_mps: float, scale: SpeedScale = "sqrt") -> np.ndarray:
    """Where speeds ``(...)`` sit on the colour scale, in [0, 1]; speeds outside the range are clipped."""
    fraction = np.clip(np.nan_to_num(np.asarray(speed_mps, np.float64)) / max_speed_mps, 0.0, 1.0)
    if scale == "sqrt":
        return np.sqrt(fraction)
    if scale == "linear":
        return fraction
    raise ValueError(f"speed scale {scale!r}: expected one of {', '.join(SPEED_SCALES)}")


def speed_colours_bgr(speed_mps: np.ndarray, max_speed_mps: float, scale: SpeedScale = "sqrt") -> np.ndarray:
    """BGR colours ``(..., 3)`` uint8 for speeds ``(...)``; speeds outside the range are clipped."""
    index = speed_fraction(speed_mps, max_speed_mps, scale) * 255.0
    return speed_scale_lut()[np.round(index).astype(np.int64)]


def legend_ticks_mps(max_speed_mps: float, scale: SpeedScale) -> list[float]:
    """The speeds the legend labels: evenly spread on the linear scale; on the sqrt scale 0, 5, 10, 20 and the
    top (for a top of 30 m/s; scaled with it), round numbers spread along the bar."""
    if scale == "linear":
        return [max_speed_mps * k / 4 for k in range(5)]
    return [max_speed_mps * k / 30.0 for k in (0.0, 5.0, 10.0, 20.0)] + [max_speed_mps]


def legend_tick_rows(max_speed_mps: float, scale: SpeedScale, top_row: int, height_px: int) -> list[int]:
    """The image row of each of :func:`legend_ticks_mps` on a bar ``height_px`` tall from ``top_row``."""
    return [int(round(top_row + height_px - 1 - (height_px - 1) * float(speed_fraction(v, max_speed_mps, scale))))
            for v in legend_ticks_mps(max_speed_mps, scale)]


def draw_speed_legend(image: np.ndarray, *, max_speed_mps: float, top_left_px: tuple[int, int],
                      size_px: tuple[int, int] = (12, 110), scale: SpeedScale = "sqrt") -> None:
    """Draw a vertical colour bar (fast at the top) with tick labels in m/s, in place.

    The bar shrinks to fit small images (at most 40% of the height); below 24 px it is left out.
    """
    x0, y0 = top_left_px
    width, height = size_px
    height = min(height, int(0.4 * image.shape[0]), image.shape[0] - y0 - 2)
    if height < 24 or x0 + width + 20 > image.shape[1]:
        return
    fractions = np.linspace(1.0, 0.0, height)
    bar = speed_scale_lut()[np.round(fractions * 255.0).astype(np.int64)][:, None, :]
    image[y0:y0 + height, x0:x0 + width] = np.broadcast_to(bar, (height, width, 3))
    cv2.rectangle(image, (x0 - 1, y0 - 1), (x0 + width, y0 + height), (230, 230, 230), 1, cv2.LINE_AA)
    rows = legend_tick_rows(max_speed_mps, scale, y0, height)
    for value, y in zip(legend_ticks_mps(max_speed_mps, scale), rows):
        cv2.putText(image, f"{value:.0f}", (x0 + width + 3, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                    (235, 235, 235), 1, cv2.LINE_AA)
    cv2.putText(image, "m/s", (x0 - 2, y0 - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (235, 235, 235), 1, cv2.LINE_AA)
