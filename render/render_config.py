"""What the render stage draws and how (``configs/render.yaml``, sections ``bev`` and ``front_view``)."""

from __future__ import annotations

import dataclasses
from typing import Literal

from drivemrp.config import setting

SpeedScale = Literal["linear", "sqrt"]   # how speed maps onto the colour scale (render/speed_colours.py)

DASH_M = (3.0, 6.0)  # dashed lane lines: 3 m of paint, 6 m of gap (the BEV's default; the front view's)


@dataclasses.dataclass(frozen=True)
class BevConfig:
    """The top-down layout: ego frame, heading up, fitted to each scene (or a fixed scale and ego place)."""

    width_px: int = setting(256, min=64, max=4096, doc="portrait: paths run up the picture, so a narrow frame "
                                                        "spends its pixels on the road, not beside it")
    height_px: int = setting(448, min=64, max=4096)
    metres_per_pixel: float = setting(0.25, min=0.02, max=5.0)
    ego_row_fraction: float = setting(0.75, min=0.0, max=1.0, doc="ego rear axle row, from the top")
    max_speed_mps: float = setting(30.0, min=1.0, max=100.0, doc="top of the speed colour scale")
    speed_scale: SpeedScale = setting(
        "sqrt", doc="colour at sqrt(speed / max_speed_mps) (sqrt: half the colours for the slowest quarter, so a "
                    "crawl and a stop differ) or at speed / max_speed_mps (linear)")
    draw_history: bool = setting(True, doc="the ego's past 2 s as a faded line")
    draw_agent_ids: bool = setting(True)
    draw_legend: bool = setting(True)
    trajectory_thickness_px: int = setting(3, min=1, max=32, doc="path width; 3 px at 448 px stays >= 1 px "
                                                                 "at the 224-448 px a VLM's processor resizes to")
    dash_m: tuple[float, float] = setting(DASH_M, min=0.1, max=100.0, doc="dashed lines: paint, gap")
    framing: Literal["fit", "fixed"] = setting(
        "fit", doc="fit: per scene, the scale and the ego's place are chosen so that every drawn path, the ego and "
                   "the lanes beside it fill the frame (never leaving it); fixed: metres_per_pixel and "
                   "ego_row_fraction as given")
    fit_margin_m: float = setting(6.0, min=0.0, max=100.0, doc="fit: room around the paths ahead, behind and aside")
    fit_min_half_width_m: float = setting(9.0, min=1.0, max=200.0,
                                          doc="fit: at least this much to each side of the ego (the lanes beside it)")
    fit_min_length_m: float = setting(30.0, min=5.0, max=1000.0, doc="fit: at least this much along the heading")
    fit_metres_per_pixel: tuple[float, float] = setting((0.06, 0.6), min=0.01, max=5.0, ordered=True,
                                                        doc="fit: the scale stays in this range")
    agent_history_s: float = setting(2.0, min=0.0, max=10.0,
                                     doc="road users' past over this long: their centre's track and their outline a second back (t0 and before "
                                         "only: nobody knows their future)")
    agent_velocity_arrow_s: float = setting(1.0, min=0.0, max=5.0,
                                            doc="road users' velocity as an arrow this many seconds long")
    draw_scale_bar: bool = setting(True, doc="a metre scale bar (the scale changes with the framing)")
    road_users_over_path_alpha: float = setting(
        0.75, min=0.0, max=1.0,
        doc="road users' boxes drawn again over the path at this opacity: a path that runs into a car goes under "
            "it instead of hiding it (0: the path over everything)")
    footprint_band_alpha: float = setting(
        0.0, min=0.0, max=1.0, doc="the area the ego's body sweeps along the path, tinted in the path's speed colours "
                                   "with its edge outlined, at this alpha (0: off; 0.35 reads well): a collision is "
                                   "the body, not the rear axle's line, meeting a road user (off by default: "
                                   "neither the pixel probe nor the tiny VLM read collisions better with it)")
    closest_approach_within_m: float = setting(
        3.0, min=0.0, max=50.0,
        doc="for each road user the plan passes within this distance if it keeps its t0 velocity, the ego's and its "
            "outline at the moment of closest approach, joined to where it is now (0: off): contact with a moving "
            "road user is then two outlines touching, not timing to be read off the path against an arrow")
    closest_approach_fill_alpha: float = setting(
        0.45, min=0.0, max=1.0, doc="the closest-approach outlines also filled at this alpha (0: outlines only): "
                                   "translucent, so where the two bodies overlap both colours show")
    closest_approach_max_road_users: int = setting(2, min=1, max=64,
                                                   doc="closest-approach marks for at most this many road users, "
                                                       "nearest first")
    closest_approach_contact_ring_px: int = setting(
        14, min=0, max=256, doc="where the marks' two bodies touch (a contact if the road user keeps its t0 "
                               "velocity), a white ring of this radius (px; a third as thick) around the place "
                               "they meet (0: off): at the size a model sees the picture, touching and a metre "
                               "apart look alike")


@dataclasses.dataclass(frozen=True)
class FrontViewConfig:
    """The front camera view: the scene image (or a synthetic one) with the trajectory projected in."""

    width_px: int = setting(640, min=64, max=8192, doc="output width; the camera is rescaled to it")
    near_plane_m: float = setting(0.5, min=0.01, max=10.0, doc="geometry closer to the camera is clipped")
    far_m: float = setting(150.0, min=10.0, max=2000.0, doc="the synthetic view draws the ground this far")
    ribbon: bool = setting(True, doc="the trajectory as a ribbon of the ego's width; else a thick line")
    ribbon_alpha: float = setting(0.6, min=0.0, max=1.0, doc="over a camera image the marking under the ribbon shows "
                                                             "through; synthetic views draw markings over it")
    max_speed_mps: float = setting(30.0, min=1.0, max=100.0)
    speed_scale: SpeedScale = setting("sqrt", doc="as the BEV's")
    draw_legend: bool = setting(True)
    virtual_camera: bool = setting(True, doc="scenes recorded without a camera (CommonRoad, Argoverse 2 forecasting) "
                                             "get the synthetic view from a standard front camera (the middle of "
                                             "the procedural camera's ranges), as procedural scenes do; false: "
                                             "their samples have the BEV only")


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """The render stage's file (``configs/render.yaml``): both pictures' settings."""

    bev: BevConfig = dataclasses.field(default_factory=BevConfig)
    front_view: FrontViewConfig = dataclasses.field(default_factory=FrontViewConfig)
