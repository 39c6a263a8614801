"""The scene: the simulator's input, as typed pytrees of padded arrays.

Every scene is in the **ego frame at t0**: x forward, y left, metres, radians,
seconds, the origin at the ego's rear axle (as nuPlan stores it). Vectors
(velocities, accelerations) are expressed in that same t0 frame at every step.
Every array is fixed-size and padded; a boolean ``valid`` mask says which
entries are real. Invalid entries hold zeros and carry no meaning.

Shape symbols used in docstrings and in ``FIELD_SPECS``:

- ``H``: history steps including t0 (``num_history_steps + 1``; t0 is the last)
- ``F``: future steps (``num_future_steps``), for the ego's logged future
- ``T``: all agent steps, history then future (``H + num_future_steps``)
- ``A``: agent slots; ``L``: lanes; ``P``: points per lane centreline
- ``S``: line segments; ``G``: drivable polygons; ``V``: vertices per polygon
- ``C``: crosswalks; ``W``: vertices per crosswalk

Any number of leading batch dimensions ``...`` may precede these (see
:func:`stack_scenes`). ``docs/scene-format.md`` documents every field for
users who bring scenes from other datasets.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any, ClassVar

import chex
import jax
import numpy as np

from drivemrp.config import setting


class AgentType(enum.IntEnum):
    """``agents.agent_type`` values."""

    UNSET = 0
    VEHICLE = 1
    PEDESTRIAN = 2
    BICYCLE = 3
    STATIC_OBJECT = 4


class LineType(enum.IntEnum):
    """``road_map.line_type`` values: how a painted line or edge may be crossed."""

    VIRTUAL = 0       # no paint (inside intersections, lane connector borders)
    DASHED = 1        # may be crossed (legal lane change)
    SOLID = 2         # must not be crossed
    DOUBLE_SOLID = 3  # must not be crossed (usually the centre line of a two-way road)
    ROAD_EDGE = 4     # the kerb / edge of the carriageway
    STOP_LINE = 5     # painted stop line across a lane


class TrafficLightState(enum.IntEnum):
    """``road_map.lane_traffic_light`` values at t0."""

    UNKNOWN = 0
    GREEN = 1
    YELLOW = 2
    RED = 3


@dataclasses.dataclass(frozen=True)
class SceneLimits:
    """Padding sizes and the time grid shared by every scene of a run."""

    num_history_steps: int = setting(20, min=1, max=200, doc="steps before t0 (2 s at 0.1 s)")
    num_future_steps: int = setting(30, min=1, max=300, doc="steps after t0 (3 s at 0.1 s)")
    dt_s: float = setting(0.1, min=0.01, max=1.0, doc="time step, s")
    max_agents: int = setting(64, min=1, max=1024)
    max_lanes: int = setting(32, min=1, max=1024)
    lane_points: int = setting(48, min=2, max=1024, doc="points per lane centreline")
    max_line_segments: int = setting(512, min=1, max=16384)
    max_drivable_polygons: int = setting(8, min=1, max=1024)
    polygon_vertices: int = setting(160, min=3, max=4096)
    max_crosswalks: int = setting(8, min=1, max=256)
    crosswalk_vertices: int = setting(8, min=3, max=64)

    @property
    def num_history_with_current(self) -> int:
        return self.num_history_steps + 1

    @property
    def num_steps(self) -> int:
        return self.num_history_steps + 1 + self.num_future_steps

    def symbol_sizes(self) -> dict[str, int]:
        """The size of every shape symbol (see the module docstring)."""
        return {"H": self.num_history_with_current, "F": self.num_future_steps, "T": self.num_steps,
                "A": self.max_agents,
                "L": self.max_lanes, "P": self.lane_points, "S": self.max_line_segments,
                "G": self.max_drivable_polygons, "V": self.polygon_vertices,
                "C": self.max_crosswalks, "W": self.crosswalk_vertices}


# A field spec: (dtype kind, trailing shape symbols, name of the mask that marks valid entries or None).
# Kinds: "f" float32, "b" bool, "i" int32.
FieldSpec = tuple[str, tuple[Any, ...], str | None]


@chex.dataclass(frozen=True, mappable_dataclass=False)
class EgoHistory:
    """The ego over the history, t0 last, and its logged future where the source has one. Pose at the rear axle.

    Shapes: per-step fields ``(..., H)``; ``future_*`` ``(..., F)`` (steps after t0, invalid when the source
    has no log, e.g. procedural scenes); sizes ``(...)``.
    """

    x_m: Any
    y_m: Any
    heading_rad: Any     # CCW from the t0 x axis, in [-pi, pi]
    vx_mps: Any          # velocity, t0 frame
    vy_mps: Any
    ax_mps2: Any         # acceleration, t0 frame
    ay_mps2: Any
    valid: Any           # bool
    length_m: Any
    width_m: Any
    rear_axle_to_center_m: Any  # box centre = rear axle + this along the heading
    future_x_m: Any      # the logged future (what the human driver did), t0 frame
    future_y_m: Any
    future_heading_rad: Any
    future_valid: Any    # bool (..., F)

    FIELD_SPECS: ClassVar[dict[str, FieldSpec]] = {
        "x_m": ("f", ("H",), "valid"), "y_m": ("f", ("H",), "valid"),
        "heading_rad": ("f", ("H",), "valid"),
        "vx_mps": ("f", ("H",), "valid"), "vy_mps": ("f", ("H",), "valid"),
        "ax_mps2": ("f", ("H",), "valid"), "ay_mps2": ("f", ("H",), "valid"),
        "valid": ("b", ("H",), None),
        "length_m": ("f", (), None), "width_m": ("f", (), None), "rear_axle_to_center_m": ("f", (), None),
        "future_x_m": ("f", ("F",), "future_valid"), "future_y_m": ("f", ("F",), "future_valid"),
        "future_heading_rad": ("f", ("F",), "future_valid"), "future_valid": ("b", ("F",), None),
    }


@chex.dataclass(frozen=True, mappable_dataclass=False)
class Agents:
    """Other road users as oriented boxes over history and future. Pose at the box centre.

    Shapes: per-step fields ``(..., A, T)``; per-agent fields ``(..., A)``.
    A slot with no valid step is padding.
    """

    x_m: Any
    y_m: Any
    heading_rad: Any
    vx_mps: Any
    vy_mps: Any
    valid: Any           # bool (..., A, T); missing observations are invalid, never invented
    length_m: Any        # along the heading
    width_m: Any
    height_m: Any
    agent_type: Any      # int32 AgentType
    track_id: Any        # int32, unique per scene among used slots

    FIELD_SPECS: ClassVar[dict[str, FieldSpec]] = {
        "x_m": ("f", ("A", "T"), "valid"), "y_m": ("f", ("A", "T"), "valid"),
        "heading_rad": ("f", ("A", "T"), "valid"),
        "vx_mps": ("f", ("A", "T"), "valid"), "vy_mps": ("f", ("A", "T"), "valid"),
        "valid": ("b", ("A", "T"), None),
        "length_m": ("f", ("A",), None), "width_m": ("f", ("A",), None), "height_m": ("f", ("A",), None),
        "agent_type": ("i", ("A",), None), "track_id": ("i", ("A",), None),
    }


@chex.dataclass(frozen=True, mappable_dataclass=False)
class RoadMap:
    """Lanes, typed line segments, drivable area and crosswalks, padded.

    Shapes: lanes ``(..., L, P, 2)`` / ``(..., L)``; segments ``(..., S, 2)`` / ``(..., S)``;
    drivable polygons ``(..., G, V, 2)``; crosswalks ``(..., C, W, 2)``.
    The drivable area is the union of the valid polygons not marked
    ``drivable_is_hole`` minus the union of those marked (islands, medians,
    city blocks enclosed by roads); a polygon's vertices are its valid entries
    in order (implicitly closed). :func:`drivable_rings` splits them.
    """

    lane_centerline_xy_m: Any   # (..., L, P, 2) driving direction = point order
    lane_centerline_valid: Any  # (..., L, P)
    lane_width_m: Any           # (..., L)
    lane_speed_limit_mps: Any   # (..., L), 0 where unknown
    lane_traffic_light: Any     # (..., L) int32 TrafficLightState at t0
    line_start_xy_m: Any        # (..., S, 2)
    line_end_xy_m: Any          # (..., S, 2)
    line_type: Any              # (..., S) int32 LineType
    line_id: Any                # (..., S) int32, segments of one painted polyline share it
    line_valid: Any             # (..., S)
    drivable_xy_m: Any          # (..., G, V, 2)
    drivable_valid: Any         # (..., G, V)
    drivable_is_hole: Any       # (..., G) bool: the polygon is cut out of the drivable area
    crosswalk_xy_m: Any         # (..., C, W, 2)
    crosswalk_valid: Any        # (..., C, W)

    FIELD_SPECS: ClassVar[dict[str, FieldSpec]] = {
        "lane_centerline_xy_m": ("f", ("L", "P", 2), "lane_centerline_valid"),
        "lane_centerline_valid": ("b", ("L", "P"), None),
        "lane_width_m": ("f", ("L",), None),
        "lane_speed_limit_mps": ("f", ("L",), None),
        "lane_traffic_light": ("i", ("L",), None),
        "line_start_xy_m": ("f", ("S", 2), "line_valid"),
        "line_end_xy_m": ("f", ("S", 2), "line_valid"),
        "line_type": ("i", ("S",), None),
        "line_id": ("i", ("S",), None),
        "line_valid": ("b", ("S",), None),
        "drivable_xy_m": ("f", ("G", "V", 2), "drivable_valid"),
        "drivable_valid": ("b", ("G", "V"), None),
        "drivable_is_hole": ("b", ("G",), None),
        "crosswalk_xy_m": ("f", ("C", "W", 2), "crosswalk_valid"),
        "crosswalk_valid": ("b", ("C", "W"), None),
    }


@chex.dataclass(frozen=True, mappable_dataclass=False)
class Camera:
    """An optional front camera (OpenCV pinhole model with distortion).

    Camera frame: x right, y down, z forward (optical axis).
    Shapes: ``intrinsics (..., 3, 3)``, ``distortion (..., 5)`` as (k1, k2, p1, p2, k3),
    ``camera_from_ego (..., 4, 4)`` (maps ego-frame points to camera-frame points),
    ``image_size_px (..., 2)`` as (width, height), ``present (...)``.
    """

    intrinsics: Any
    distortion: Any
    camera_from_ego: Any
    image_size_px: Any
    present: Any

    FIELD_SPECS: ClassVar[dict[str, FieldSpec]] = {
        "intrinsics": ("f", (3, 3), None), "distortion": ("f", (5,), None),
        "camera_from_ego": ("f", (4, 4), None), "image_size_px": ("i", (2,), None),
        "present": ("b", (), None),
    }


@chex.dataclass(frozen=True, mappable_dataclass=False)
class Scene:
    """One scene (or a batch of them): ego history, agents, map, camera, time grid.

    ``time_s (..., T)`` is relative to t0: history steps are negative, t0 is
    index ``H - 1`` and equals 0.
    """

    ego: EgoHistory
    agents: Agents
    road_map: RoadMap
    camera: Camera
    time_s: Any

    FIELD_SPECS: ClassVar[dict[str, FieldSpec]] = {"time_s": ("f", ("T",), None)}

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(np.shape(self.ego.valid)[:-1])

    @property
    def current_index(self) -> int:
        """Index of t0 along the agents' time axis."""
        return int(np.shape(self.ego.valid)[-1]) - 1

    def validate(self, source: str | None = None) -> None:
        """Raise SceneValidationError naming the field on the first broken rule (see scene_validation)."""
        from drivemrp.sim.scene.validation import validate_scene

        validate_scene(self, source)


@dataclasses.dataclass(frozen=True)
class SceneMeta:
    """What a scene is and where it came from (kept beside the arrays, not in the pytree)."""

    scene_id: str                     # unique within a dataset; sample ids derive from it
    source: str                       # "procedural", "nuplan", "av2", ...
    log_name: str = ""                # the log (or procedural seed) the scene belongs to; splits group by it
    scene_token: str = ""
    timestamp_us: int = 0             # t0 in the source's clock
    location: str = ""
    scenario_type: str = ""
    camera_image_path: str | None = None  # the front image, relative to the data root, if any
    attributes: dict = dataclasses.field(default_factory=dict)  # JSON-able facts (road type, lanes, ...)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> "SceneMeta":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown or "scene_id" not in data or "source" not in data:
            raise ValueError(f"scene meta keys {sorted(data)}; expected scene_id, source and any of {sorted(names)}")
        return cls(**data)


SUBSTRUCTS: dict[str, type] = {"ego": EgoHistory, "agents": Agents, "road_map": RoadMap, "camera": Camera}

KIND_DTYPES = {"f": np.float32, "b": np.bool_, "i": np.int32}  # FieldSpec kind -> dtype


def iter_field_specs():
    """Yield ``(dotted_name, spec)`` for every array of the scene contract, in file order."""
    for sub_name, cls in SUBSTRUCTS.items():
        for field_name, spec in cls.FIELD_SPECS.items():
            yield f"{sub_name}.{field_name}", spec
    for field_name, spec in Scene.FIELD_SPECS.items():
        yield field_name, spec


def iter_field_arrays(scene: Scene):
    """Yield ``(dotted_name, array, spec)`` for every array of a scene."""
    for name, spec in iter_field_specs():
        holder = scene
        for part in name.split(".")[:-1]:
            holder = getattr(holder, part)
        yield name, getattr(holder, name.rsplit(".", 1)[-1]), spec


def scene_from_flat(arrays: dict[str, np.ndarray]) -> Scene:
    """Build a Scene from ``{'ego.x_m': array, ...}`` (the on-disk naming)."""
    parts = {}
    for sub_name, cls in SUBSTRUCTS.items():
        parts[sub_name] = cls(**{name: arrays[f"{sub_name}.{name}"] for name in cls.FIELD_SPECS})
    return Scene(**parts, **{name: arrays[name] for name in Scene.FIELD_SPECS})


def scene_to_flat(scene: Scene) -> dict[str, np.ndarray]:
    return {name: np.asarray(array) for name, array, _ in iter_field_arrays(scene)}


def empty_scene(limits: SceneLimits) -> dict[str, np.ndarray]:
    """Zeroed flat arrays of one scene at ``limits`` (all masks False), to be filled by a source."""
    sizes = limits.symbol_sizes()
    flat = {}
    for name, (kind, symbols, _) in iter_field_specs():
        shape = tuple(sizes[s] if isinstance(s, str) else s for s in symbols)
        flat[name] = np.zeros(shape, dtype=KIND_DTYPES[kind])
    return flat


def stack_scenes(scenes: list[Scene]) -> Scene:
    """Stack scenes of equal padding into one batch with a leading dimension."""
    if not scenes:
        raise ValueError("stack_scenes needs at least one scene")
    return jax.tree_util.tree_map(lambda *leaves: np.stack(leaves), *scenes)


def concatenate_scenes(batches: list[Scene]) -> Scene:
    """Join batches with batch shape ``(N_i,)`` into one ``(sum N_i,)`` batch."""
    if not batches:
        raise ValueError("concatenate_scenes needs at least one batch")
    return jax.tree_util.tree_map(lambda *leaves: np.concatenate(leaves), *batches)


def drivable_rings(road: RoadMap) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The drivable area of one (unbatched) road map as ``(outer rings, hole rings)``, each ring ``(n, 2)``
    with n >= 3: the area is the union of the outer rings minus the union of the holes."""
    outer, holes = [], []
    for polygon, valid, hole in zip(np.asarray(road.drivable_xy_m), np.asarray(road.drivable_valid),
                                    np.asarray(road.drivable_is_hole)):
        if valid.sum() >= 3:
            (holes if hole else outer).append(polygon[valid])
    return outer, holes


def index_scene(batch: Scene, index: int | slice) -> Scene:
    """Take scene ``index`` (or a slice of scenes) from a batch along the leading dimension."""
    return jax.tree_util.tree_map(lambda leaf: leaf[index], batch)

