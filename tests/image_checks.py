"""What a picture a user opens must be: a PNG that decodes, of a readable size, with something drawn on it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def assert_drawn_png(path: Path, min_side_px: int = 150, min_colours: int = 30, min_ink: float = 0.02) -> None:
    """Decodes; both sides at least ``min_side_px``; more than ``min_colours`` colours (text, axes, cells, not
    a flat fill); at least ``min_ink`` of the pixels differ from the most common colour (the background)."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, f"{path}: not a decodable image"
    height, width = image.shape[:2]
    assert min(height, width) >= min_side_px, f"{path}: {width} x {height} px"
    colours, counts = np.unique(image.reshape(-1, 3), axis=0, return_counts=True)
    assert len(colours) > min_colours, f"{path}: {len(colours)} colours"
    assert 1.0 - counts.max() / counts.sum() >= min_ink, f"{path}: almost all background"
