"""The user prompt of the dataset and of training / prediction (no stage imports: render and vlm share it).

The wording is ours. It says what the images show, asks for the three
sections and one of the five risks. For the "VLM reads coordinates"
ablation the trajectory is written as waypoints instead of being drawn.
"""

from __future__ import annotations

import dataclasses

from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER

_BEV = ("a bird's-eye-view layout of a driving scene centred on the ego vehicle (green box, heading up)")
_FRONT = "the ego's front camera view"
_DRAWN = ("The ego's planned trajectory for the next {horizon} is drawn in {where}, coloured by speed (purple slow, "
          "yellow fast; see the scale). ")
_MARKS = ("Where the plan closes in on a road user, translucent boxes{where} show the ego (green) and "
          "that road user where each would be when they come closest, if the road user keeps its current velocity. ")
_RINGS = "A white ring marks where the ego would run into that road user. "
DEFAULT_HORIZON_S = 3.0  # 30 poses at 0.1 s, the scene format's default grid


def horizon_words(horizon_s: float) -> str:
    """``3.0`` -> ``'3 seconds'``, ``2.5`` -> ``'2.5 seconds'``, ``1.0`` -> ``'1 second'``."""
    value = f"{horizon_s:.1f}".rstrip("0").rstrip(".")
    return f"{value} second" + ("" if value == "1" else "s")
TASK = ("Describe the scene, analyse the planned trajectory, and judge its risk as exactly one of: "
        + ", ".join(LABEL_WORDS[n] for n in LABELS_IN_ORDER) + ". Answer in three sections: "
        "#Scene description:, #Trajectory analysis:, #Trajectory risk:.")


@dataclasses.dataclass(frozen=True)
class BevMarks:
    """What a dataset's BEVs draw beyond the scene and the plan, for the prompt to name: the closest-approach
    marks (``bev.closest_approach_within_m`` > 0) and, with them, the contact rings
    (``bev.closest_approach_contact_ring_px`` > 0). ``metadata.json`` records both (:meth:`metadata`)."""

    closest_approach: bool = False
    contact_rings: bool = False

    @staticmethod
    def of_config(config: dict) -> "BevMarks":
        """From a synth config as a plain dict (e.g. ``metadata.json``'s ``config``)."""
        bev = config.get("bev") or {}
        marks = float(bev.get("closest_approach_within_m", 0.0) or 0.0) > 0.0
        return BevMarks(marks, marks and int(bev.get("closest_approach_contact_ring_px", 0) or 0) > 0)

    @staticmethod
    def of_metadata(metadata: dict) -> "BevMarks":
        """From ``metadata.json`` (datasets made before a key was recorded: without)."""
        marks = metadata.get("closest_approach_marks") is True
        return BevMarks(marks, marks and metadata.get("contact_rings") is True)

    def metadata(self) -> dict:
        return {"closest_approach_marks": self.closest_approach, "contact_rings": self.contact_rings}


def risk_prompt(*, bev: bool = True, front_view: bool = True, waypoints_text: str | None = None,
                horizon_s: float = DEFAULT_HORIZON_S, front_view_projection: bool = True,
                marks: BevMarks = BevMarks()) -> str:
    """The prompt for the given images; ``waypoints_text`` replaces the drawn trajectory by numbers; the
    horizon follows the dataset's time grid; ``front_view_projection=False``: the front view is shown without
    the trajectory (the ablation's "BEV + front view, no projection"); ``marks``: what the BEV draws beyond the
    scene and the plan (said only where the BEV shows the drawn plan)."""
    if bev and front_view:
        images = f"The first image is {_BEV}; the second is {_FRONT}. "
        where = "both" if front_view_projection else "the first"
    elif bev:
        images = f"The image is {_BEV}. "
        where = "it"
    elif front_view:
        images = f"The image is {_FRONT}. "
        where = "it" if front_view_projection else ""
    else:
        images, where = "", ""
    if waypoints_text is not None:
        trajectory = (f"The ego's planned trajectory for the next {horizon_words(horizon_s)}, as (t s, x m forward, "
                      f"y m left, speed m/s) in the ego frame: {waypoints_text}. ")
    else:
        trajectory = _DRAWN.format(where=where, horizon=horizon_words(horizon_s)) if where else ""
        if bev and marks.closest_approach:
            trajectory += _MARKS.format(where=" in the first image" if front_view else "")
            trajectory += _RINGS if marks.contact_rings else ""
    return images + trajectory + TASK
