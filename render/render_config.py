"""What the render stage draws and how (``configs/render.yaml``, sections ``bev`` and ``front_view``)."""

from __future__ import annotations

import dataclasses

from drivemrp.config import setting

DASH_M = (3.0, 6.0)  # dashed lane lines: 3 m of paint, 6 m of gap (the BEV's default; the front view's)


@dataclasses.dataclass(frozen=True)
class BevConfig:
    """The top-down layout: ego-frame, heading up, the ego low in the picture so the horizon fits ahead."""

    width_px: int = setting(448, min=64, max=4096)
    height_px: int = setting(448, min=64, max=4096)
    metres_per_pixel: float = setting(0.25, min=0.02, max=5.0)
    ego_row_fraction: float = setting(0.75, min=0.0, max=1.0, doc="ego rear axle row, from the top")
    max_speed_mps: float = setting(30.0, min=1.0, max=100.0, doc="top of the speed colour scale")
    draw_history: bool = setting(True, doc="the ego's past 2 s as a faded line")
    draw_agent_ids: bool = setting(True)
    draw_legend: bool = setting(True)
    trajectory_thickness_px: int = setting(3, min=1, max=32)
    dash_m: tuple[float, float] = setting(DASH_M, min=0.1, max=100.0, doc="dashed lines: paint, gap")


@dataclasses.dataclass(frozen=True)
class FrontViewConfig:
    """The front camera view: the scene image (or a synthetic one) with the trajectory projected in."""

    width_px: int = setting(640, min=64, max=8192, doc="output width; the camera is rescaled to it")
    near_plane_m: float = setting(0.5, min=0.01, max=10.0, doc="geometry closer to the camera is clipped")
    far_m: float = setting(150.0, min=10.0, max=2000.0, doc="the synthetic view draws the ground this far")
    ribbon: bool = setting(True, doc="the trajectory as a ribbon of the ego's width; else a thick line")
    ribbon_alpha: float = setting(0.75, min=0.0, max=1.0)
    max_speed_mps: float = setting(30.0, min=1.0, max=100.0)
    draw_legend: bool = setting(True)


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """The render stage's file (``configs/render.yaml``): both pictures' settings."""

    bev: BevConfig = dataclasses.field(default_factory=BevConfig)
    front_view: FrontViewConfig = dataclasses.field(default_factory=FrontViewConfig)
