"""Settings of the procedural scene generator (``configs/scenes/procedural.yaml``)."""

from __future__ import annotations

import dataclasses

from drivemrp.config import section, setting
from drivemrp.sim.scene.model import SceneLimits

LAYOUTS = ("straight", "curve", "intersection", "merge")


@dataclasses.dataclass(frozen=True)
class LayoutConfig:
    """Road layouts and their geometry."""

    weights: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"straight": 0.25, "curve": 0.25, "intersection": 0.3, "merge": 0.2},
        metadata={"min": 0.0, "doc": "relative frequency of each layout"})
    lanes_ego_direction: tuple[int, int] = setting((2, 5), min=1, max=6, ordered=True,
                                                   doc="lanes in the ego's direction")
    lanes_oncoming: tuple[int, int] = setting((1, 3), min=1, max=4, ordered=True,
                                              doc="lanes the other way on two-way roads")
    two_way_probability: float = setting(0.6, min=0.0, max=1.0,
                                         doc="straight/curved roads with oncoming lanes (else one-way, median edge)")
    lane_width_m: tuple[float, float] = setting((3.0, 3.8), min=2.5, max=5.0, ordered=True)
    curve_radius_m: tuple[float, float] = setting((80.0, 600.0), min=30.0, max=5000.0, ordered=True)
    road_behind_m: float = setting(50.0, min=10.0, max=500.0, doc="map extent behind the ego")
    road_ahead_m: float = setting(110.0, min=30.0, max=500.0, doc="map extent ahead of the ego")
    solid_lane_line_probability: float = setting(0.15, min=0.0, max=1.0,
                                                 doc="chance that a line between same-direction lanes is solid")
    intersection_distance_m: tuple[float, float] = setting((18.0, 60.0), min=5.0, max=200.0, ordered=True,
                                                           doc="ego to the intersection centre")
    crosswalk_width_m: tuple[float, float] = setting((3.0, 4.5), min=1.0, max=10.0, ordered=True)
    merge_distance_m: tuple[float, float] = setting((-10.0, 50.0), min=-100.0, max=200.0, ordered=True,
                                                    doc="ego to the start of the acceleration lane")
    acceleration_lane_m: tuple[float, float] = setting((60.0, 120.0), min=20.0, max=400.0, ordered=True)
    speed_limit_mps: tuple[float, float] = setting((8.3, 33.3), min=1.0, max=40.0, ordered=True)
    segment_length_m: float = setting(5.0, min=0.5, max=50.0, doc="line sampling step on curves")

    def __post_init__(self):
        unknown = set(self.weights) - set(LAYOUTS)
        if unknown:
            raise ValueError(f"layout.weights: unknown layout(s) {sorted(unknown)}; expected {list(LAYOUTS)}")
        if sum(self.weights.values()) <= 0:
            raise ValueError("layout.weights: at least one weight must be > 0")


@dataclasses.dataclass(frozen=True)
class TrafficConfig:
    """Agents and their behaviour."""

    vehicles_per_100m_per_lane: tuple[float, float] = setting((0.8, 4.0), min=0.0, max=20.0, ordered=True)
    time_headway_s: tuple[float, float] = setting((1.0, 2.5), min=0.3, max=10.0, ordered=True)
    min_gap_m: float = setting(2.5, min=0.5, max=20.0, doc="bumper-to-bumper gap at standstill")
    desired_speed_factor: tuple[float, float] = setting((0.7, 1.1), min=0.0, max=2.0, ordered=True,
                                                        doc="lane speed as a fraction of the limit")
    lane_change_probability: float = setting(0.08, min=0.0, max=1.0, doc="per vehicle")
    lane_change_duration_s: tuple[float, float] = setting((3.0, 5.0), min=1.0, max=10.0, ordered=True)
    lead_vehicle_probability: float = setting(0.9, min=0.0, max=1.0,
                                              doc="chance of a lead vehicle in the ego lane within 60 m")
    slow_lead_probability: float = setting(0.6, min=0.0, max=1.0,
                                           doc="an added lead is slow or stopped (0-45% of the ego's speed)")
    truck_probability: float = setting(0.1, min=0.0, max=1.0)
    pedestrians: tuple[int, int] = setting((0, 4), min=0, max=32, ordered=True)
    jaywalker_probability: float = setting(0.1, min=0.0, max=1.0)
    cyclist_probability: float = setting(0.3, min=0.0, max=1.0)
    parked_vehicles: tuple[int, int] = setting((0, 3), min=0, max=32, ordered=True)
    static_object_probability: float = setting(0.15, min=0.0, max=1.0, doc="cones/barriers on the shoulder")
    idm_max_accel_mps2: float = setting(1.5, min=0.1, max=5.0)
    idm_comfort_decel_mps2: float = setting(2.5, min=0.1, max=8.0)


@dataclasses.dataclass(frozen=True)
class EgoConfig:
    """The ego vehicle (defaults: nuPlan's Chrysler Pacifica)."""

    length_m: float = setting(5.176, min=1.0, max=20.0)
    width_m: float = setting(2.297, min=0.5, max=4.0)
    rear_axle_to_center_m: float = setting(1.461, min=0.0, max=10.0)
    speed_mps: tuple[float, float] = setting((0.0, 30.0), min=0.0, max=60.0, ordered=True)
    stopped_probability: float = setting(0.08, min=0.0, max=1.0)
    creeping_probability: float = setting(0.2, min=0.0, max=1.0,
                                          doc="share of moving egos that creep at creeping_speed_mps (queues, "
                                              "urban crawl) instead of 0.3-1.1 times the speed limit: without "
                                              "them a slow path is nearly always a hard stop, and a model trained "
                                              "here calls slow real drives abnormal decelerations")
    creeping_speed_mps: tuple[float, float] = setting((0.5, 4.0), min=0.0, max=60.0, ordered=True)
    accel_mps2: tuple[float, float] = setting((-2.0, 1.5), min=-8.0, max=8.0, ordered=True)
    lateral_offset_m: float = setting(0.3, min=0.0, max=2.0, doc="max offset from the lane centre")
    heading_noise_rad: float = setting(0.02, min=0.0, max=0.5)


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """The front camera, about nuPlan's CAM_F0."""

    image_width_px: int = setting(1920, min=16, max=8192)
    image_height_px: int = setting(1080, min=16, max=8192)
    horizontal_fov_deg: tuple[float, float] = setting((60.0, 70.0), min=10.0, max=170.0, ordered=True)
    mount_x_m: tuple[float, float] = setting((1.6, 1.8), min=-5.0, max=10.0, ordered=True,
                                             doc="ahead of the rear axle")
    mount_height_m: tuple[float, float] = setting((1.45, 1.6), min=0.3, max=5.0, ordered=True)
    pitch_down_deg: tuple[float, float] = setting((0.5, 3.0), min=-20.0, max=20.0, ordered=True)


@dataclasses.dataclass(frozen=True)
class ProceduralSceneConfig:
    """The whole generator config."""

    limits: SceneLimits = section(SceneLimits)
    layout: LayoutConfig = section(LayoutConfig)
    traffic: TrafficConfig = section(TrafficConfig)
    ego: EgoConfig = section(EgoConfig)
    camera: CameraConfig = section(CameraConfig)
    scenes_per_file: int = setting(250, min=1, max=100000, doc="scenes per scene file (shard)")
