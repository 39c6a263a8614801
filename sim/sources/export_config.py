"""``drivemrp scenes export`` settings (``configs/scenes/export.yaml``), shared by the nuPlan, AV2 and CommonRoad
readers.

AV2 reads ``limits``, ``anchor_every_s``, ``map_radius_m``, ``step_tolerance_s``, ``logs`` and
``require_camera``; ``scenario_types``, ``locations``, ``camera_channel`` and ``boundary_types`` are nuPlan's;
CommonRoad reads ``limits``, ``anchor_every_s``, ``map_radius_m``, ``logs`` (file names without ``.xml``) and
its own ``commonroad_ego`` and ``commonroad_min_history_s``.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from drivemrp.config import mapping_setting, section, setting
from drivemrp.sim.scene.model import SceneLimits

LINE_TYPE_NAMES = ("virtual", "dashed", "solid", "double_solid", "road_edge", "stop_line")


@dataclasses.dataclass(frozen=True)
class SceneExportConfig:
    """Scenario anchors, the map radius, filters; nuPlan's boundary-type mapping."""

    limits: SceneLimits = section(SceneLimits)
    anchor_every_s: float = setting(1.0, min=0.1, max=600.0, doc="one scene every this many seconds of a log")
    scenario_types: tuple[str, ...] = setting((), doc="only anchors tagged with these types (empty = every anchor)")
    locations: tuple[str, ...] = setting((), doc="only logs of these log.location values (empty = all)")
    logs: tuple[str, ...] = setting((), doc="only these log names (empty = all)")
    require_camera: bool = setting(False, doc="skip scenes without a CAM_F0 image within 50 ms of t0")
    map_radius_m: float = setting(80.0, min=10.0, max=1000.0, doc="map elements within this distance of the ego")
    step_tolerance_s: float = setting(0.025, min=0.001, max=0.5, doc="a sweep this close to a 0.1 s grid time "
                                                                     "fills that step; otherwise it is invalid")
    camera_channel: str = setting("CAM_F0", doc="the camera whose calibration and images the scenes carry")
    boundary_types: dict[str, float] = mapping_setting(
        {"0": 1.0, "2": 2.0}, doc="boundaries.boundary_type_fid -> LineType value (1 dashed, 2 solid, 3 double "
                                  "solid, 0 virtual); undocumented by the devkit: 0 dashed, 2 solid, others virtual")

    commonroad_ego: Literal["longest", "all"] = setting(
        "longest", doc="CommonRoad: the recorded vehicle each scene is built around: the one observed longest, or "
                       "every vehicle in turn (--ego)")
    commonroad_min_history_s: float = setting(1.0, min=0.0, max=60.0,
                                              doc="CommonRoad: an anchor needs at least this much history (the "
                                                  "scenarios are often 4-6 s long); earlier steps are invalid")
    stop_line_types: tuple[Literal["ped_crossing", "stop_sign", "traffic_light", "turn_stop", "yield", "unknown"],
                           ...] = setting(("stop_sign", "traffic_light"),
                                          doc="stop_polygons whose stop_polygon_type_fid (devkit StopLineType) "
                                              "becomes a painted stop line; turn stops and crossing areas are not "
                                              "lines on the road")

    def __post_init__(self):
        for key, value in self.boundary_types.items():
            if not key.lstrip("-").isdigit() or value not in (0, 1, 2, 3, 4, 5):
                raise ValueError(f"boundary_types: {key!r}: {value!r}; expected integer keys and LineType values 0-5")
