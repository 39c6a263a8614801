"""One spelling of a scene's location across sources: lowercase words joined by ``_`` (nuPlan's ``log.location``
style, e.g. ``las_vegas``).

Sources spell cities differently: AV2 sensor maps name them by code (``PIT``, ``MIA``), AV2 motion-forecasting
parquet files by lowercase name (``austin``), nuPlan logs as ``las_vegas`` and its maps as
``us-nv-las-vegas-strip``. Stats, splits by location and captions read one style.
"""

from __future__ import annotations

import re

# AV2's six cities (av2-api ``CityName``) and nuPlan's four map locations (devkit ``MAP_LOCATIONS``).
KNOWN_LOCATIONS = {
    "pit": "pittsburgh", "mia": "miami", "atx": "austin", "dtw": "detroit", "pao": "palo_alto",
    "wdc": "washington_dc",
    "sg-one-north": "singapore", "us-ma-boston": "boston", "us-nv-las-vegas-strip": "las_vegas",
    "us-pa-pittsburgh-hazelwood": "pittsburgh",
}


def location_name(raw: str | None) -> str:
    """``'PIT'`` -> ``'pittsburgh'``, ``'Austin'`` -> ``'austin'``, ``'las_vegas'`` stays; ``''`` for none."""
    text = (raw or "").strip().lower()
    if not text:
        return ""
    return KNOWN_LOCATIONS.get(text) or re.sub(r"[^a-z0-9]+", "_", text).strip("_")


def global_pose(origin_xy, yaw_rad: float, frame: str) -> dict:
    """Where the scene is: the ego's t0 rear-axle pose in the source's own frame (scene attribute
    ``ego_pose_global``), which turns a global-frame trajectory into the scene's ego frame."""
    return {"x_m": float(origin_xy[0]), "y_m": float(origin_xy[1]), "heading_rad": float(yaw_rad), "frame": frame}
