"""Every colour the pictures use, in one place (BGR, OpenCV's order), chosen so that nothing but the planned
trajectory lies on the speed scale.

The speed scale is the upper 80 % of OpenCV's PLASMA colormap: purple (slow) through magenta and orange to
yellow (fast); its hues (violet to yellow, all saturated) are kept off the map and the road users, so a slow
path never reads as a chain of agents and a fast one never merges with the road edge. The map is
achromatic (lines told apart by stroke: dashed, solid, double, thick edge, bar), the road users take the
hues the scale leaves out (blue, cyan, mint; static objects red, far from PLASMA's pinks) and the ego is
green. The tests hold every colour here to a CIELAB distance (CIE76 ΔE, OpenCV's conversion) of at least
:data:`MIN_DELTA_E` from every scale colour, and every road user's from every map colour.
No heavy imports: the audit reads it too.
"""

from __future__ import annotations

MIN_DELTA_E = 20.0
SPEED_SCALE_START = 0.2      # the part of PLASMA used: its darkest fifth is too close to the dark background

# The BEV.
BACKGROUND = (28, 28, 28)
DRIVABLE = (82, 82, 82)
CROSSWALK = (150, 150, 150)
LANE_LINE = (235, 235, 235)        # dashed, solid and both strokes of a double solid line
ROAD_EDGE = (200, 200, 200)        # drawn thicker than lane lines
STOP_LINE = (255, 255, 255)        # a thick bar across the lane
TEXT = (235, 235, 235)
EGO = (40, 210, 40)                # green, as the prompt says
VEHICLE = (255, 140, 60)           # blue
PEDESTRIAN = (235, 235, 0)         # cyan
BICYCLE = (200, 255, 150)          # mint
STATIC_OBJECT = (0, 0, 255)        # red, as cones and barriers are: grey sank into the road edge beside them
UNSET_AGENT = (120, 120, 120)
CONTACT = (255, 255, 255)          # the ring where the closest-approach marks touch: the brightest thing on the road

# The front view.
SKY_TOP = (200, 150, 95)
SKY_HORIZON = (235, 215, 190)
GROUND = (70, 95, 80)
ASPHALT = (92, 92, 96)

# Legend entries (BEV and front view): name -> colour.
LEGEND = {"ego": EGO, "vehicle": VEHICLE, "pedestrian": PEDESTRIAN, "cyclist": BICYCLE, "object": STATIC_OBJECT,
          "contact": CONTACT}


def palette() -> dict[str, tuple[int, int, int]]:
    """Every non-trajectory colour by name (what the separation test and the audit check)."""
    names = ("BACKGROUND", "DRIVABLE", "CROSSWALK", "LANE_LINE", "ROAD_EDGE", "STOP_LINE", "TEXT", "EGO", "VEHICLE",
             "PEDESTRIAN", "BICYCLE", "STATIC_OBJECT", "UNSET_AGENT", "CONTACT", "SKY_TOP", "SKY_HORIZON", "GROUND", "ASPHALT")
    return {name.lower(): globals()[name] for name in names}
