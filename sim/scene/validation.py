"""``validate_scene``: check a scene (or batch) against the scene contract.

Checks, in order: every field's dtype and shape (consistent sizes across
fields), finiteness of every valid entry, value ranges (headings, enums,
sizes), frame sanity (t0 at index H-1, the ego at the origin with heading 0),
a non-empty map, and a well-formed camera where one is present. The first
problem raises :class:`SceneValidationError` naming the field and the entry.
"""

from __future__ import annotations

import math

import numpy as np

from drivemrp.errors import SceneValidationError
from drivemrp.sim.scene.model import (AgentType, LineType, Scene, TrafficLightState, KIND_DTYPES,
                                iter_field_arrays)

# The ego pose at t0 defines the frame; anything further off means the source forgot the transform.
_FRAME_TOLERANCE_M = 1e-3
_FRAME_TOLERANCE_RAD = 1e-3
_HEADING_SLACK_RAD = 1e-5


def _entry(array_shape: tuple[int, ...], flat_index: int) -> str:
    return "[" + ", ".join(str(i) for i in np.unravel_index(flat_index, array_shape)) + "]"


def validate_scene(scene: Scene, source: str | None = None) -> None:
    """Raise :class:`SceneValidationError` on the first broken rule; return None if the scene is sound."""

    def fail(field: str, problem: str) -> None:
        raise SceneValidationError(field, problem, source)

    arrays, sizes = _checked_shapes(scene, fail)
    H, T = sizes["H"], sizes["T"]
    if T <= H:
        fail("agents.x_m", f"{T} time steps but the ego history alone has {H}: no future steps")
    if sizes.get("F", T - H) != T - H:
        fail("ego.future_x_m", f"{sizes['F']} future steps, expected {T - H} (the agents' steps after t0)")
    _check_finite(scene, arrays, fail)
    _check_time_and_headings(arrays, H, fail)
    _check_ego_frame(arrays, H, fail)
    agent_exists = arrays["agents.valid"].any(axis=-1)
    for name in ("agents.length_m", "agents.width_m"):
        bad = agent_exists & ~(arrays[name] > 0)
        if bad.any():
            fail(name, f"must be > 0 for every used agent slot (slot {_entry(bad.shape, int(np.flatnonzero(bad)[0]))})")
    _check_enum(arrays, "agents.agent_type", AgentType, fail)
    _check_enum(arrays, "road_map.line_type", LineType, fail)
    _check_enum(arrays, "road_map.lane_traffic_light", TrafficLightState, fail)
    _check_map(arrays, fail)
    _check_camera(arrays, fail)


def _checked_shapes(scene: Scene, fail) -> tuple[dict, dict[str, int]]:
    """Every field present with its dtype and a shape agreeing with the others: the arrays by field name and
    the size of each shape symbol."""
    arrays = {}
    sizes: dict[str, int] = {}
    batch_shape: tuple[int, ...] | None = None
    for name, value, (kind, symbols, _) in iter_field_arrays(scene):
        if value is None:
            fail(name, "missing")
        array = np.asarray(value)
        if array.dtype != KIND_DTYPES[kind]:
            fail(name, f"dtype {array.dtype}, expected {np.dtype(KIND_DTYPES[kind]).name}")
        rank = len(symbols)
        if array.ndim < rank:
            fail(name, f"shape {array.shape} has rank {array.ndim}, expected at least {rank} "
                       f"(..., {', '.join(map(str, symbols))})")
        lead, trail = array.shape[:array.ndim - rank], array.shape[array.ndim - rank:]
        if batch_shape is None:
            batch_shape = lead
        elif lead != batch_shape:
            fail(name, f"batch shape {lead} differs from the rest of the scene {batch_shape}")
        for symbol, size in zip(symbols, trail):
            expected = symbol if isinstance(symbol, int) else sizes.setdefault(symbol, size)
            if size != expected:
                fail(name, f"shape {array.shape}: size of '{symbol}' is {size}, expected {expected} "
                           f"as in the other fields")
        arrays[name] = array
    return arrays, sizes


def _check_finite(scene: Scene, arrays: dict, fail) -> None:
    """Every float finite where its validity mask says the entry is used."""
    for name, _, (kind, symbols, mask_name) in iter_field_arrays(scene):
        if kind != "f":
            continue
        array = arrays[name]
        bad = ~np.isfinite(array)
        if mask_name is not None:
            mask = arrays[f"{name.rsplit('.', 1)[0]}.{mask_name}"]
            if array.ndim > mask.ndim:
                mask = mask[..., None]
            bad &= mask
        if bad.any():
            index = int(np.flatnonzero(bad)[0])
            fail(name, f"non-finite value {array.flat[index]} in a valid entry at {_entry(array.shape, index)}")


def _check_time_and_headings(arrays: dict, H: int, fail) -> None:
    time_s = arrays["time_s"]
    if (np.diff(time_s, axis=-1) <= 0).any():
        fail("time_s", "must be strictly increasing")
    if np.abs(time_s[..., H - 1]).max(initial=0.0) > 1e-6:
        fail("time_s", f"t0 (index {H - 1}, the last history step) must be 0")
    for name, mask_name in (("ego.heading_rad", "ego.valid"), ("agents.heading_rad", "agents.valid")):
        heading = np.where(arrays[mask_name], arrays[name], 0.0)
        out = np.abs(heading) > math.pi + _HEADING_SLACK_RAD
        if out.any():
            index = int(np.flatnonzero(out)[0])
            fail(name, f"heading {heading.flat[index]:.4f} rad at {_entry(heading.shape, index)} "
                       f"is outside [-pi, pi]")


def _check_ego_frame(arrays: dict, H: int, fail) -> None:
    """The ego valid at t0, at the origin with heading 0 there (the ego frame at t0), with a positive size."""
    if not arrays["ego.valid"][..., H - 1].all():
        fail("ego.valid", f"the ego must be valid at t0 (index {H - 1})")
    for name, tolerance, unit in (("ego.x_m", _FRAME_TOLERANCE_M, "m"), ("ego.y_m", _FRAME_TOLERANCE_M, "m"),
                                  ("ego.heading_rad", _FRAME_TOLERANCE_RAD, "rad")):
        worst = float(np.abs(arrays[name][..., H - 1]).max(initial=0.0))
        if worst > tolerance:
            fail(name, f"is {worst:.4g} {unit} at t0; the scene must be in the ego frame at t0 "
                       f"(ego at the origin, heading 0)")
    for name in ("ego.length_m", "ego.width_m"):
        if not (arrays[name] > 0).all():
            fail(name, "must be > 0")


def _check_map(arrays: dict, fail) -> None:
    has_map = (arrays["road_map.line_valid"].any(axis=-1)
               | arrays["road_map.lane_centerline_valid"].any(axis=(-1, -2))
               | arrays["road_map.drivable_valid"].any(axis=(-1, -2)))
    if not has_map.all():
        fail("road_map", "empty map: no valid lane, line segment or drivable polygon")
    lane_used = arrays["road_map.lane_centerline_valid"].sum(axis=-1)
    if ((lane_used == 1)).any():
        fail("road_map.lane_centerline_valid", "a lane with a single valid point cannot define a direction")


def _check_enum(arrays, name, enum_cls, fail) -> None:
    values = arrays[name]
    allowed = np.array([member.value for member in enum_cls], dtype=np.int32)
    bad = ~np.isin(values, allowed)
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        fail(name, f"value {values.flat[index]} at {_entry(values.shape, index)} is not a {enum_cls.__name__} "
                   f"({', '.join(f'{m.value}={m.name}' for m in enum_cls)})")


def _check_camera(arrays, fail) -> None:
    present = arrays["camera.present"]
    if not present.any():
        return
    intrinsics = arrays["camera.intrinsics"][present]
    extrinsic = arrays["camera.camera_from_ego"][present]
    if not np.isfinite(intrinsics).all():
        fail("camera.intrinsics", "non-finite value in a present camera")
    if not np.isfinite(extrinsic).all():
        fail("camera.camera_from_ego", "non-finite value in a present camera")
    if not ((intrinsics[:, 0, 0] > 0) & (intrinsics[:, 1, 1] > 0)).all():
        fail("camera.intrinsics", "focal lengths fx = K[0,0] and fy = K[1,1] must be > 0")
    if not np.allclose(intrinsics[:, 2], [0.0, 0.0, 1.0]) or not np.allclose(intrinsics[:, 1, 0], 0.0):
        fail("camera.intrinsics", "expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    rotation = extrinsic[:, :3, :3]
    identity = np.einsum("nij,nkj->nik", rotation, rotation)
    if not np.allclose(identity, np.eye(3), atol=1e-4) or not (np.linalg.det(rotation) > 0).all():
        fail("camera.camera_from_ego", "the 3x3 block must be a rotation (orthonormal, det +1)")
    if not np.allclose(extrinsic[:, 3], [0.0, 0.0, 0.0, 1.0]):
        fail("camera.camera_from_ego", "the last row must be [0, 0, 0, 1]")
    if not (arrays["camera.image_size_px"][present] > 0).all():
        fail("camera.image_size_px", "width and height must be > 0")
    if not np.isfinite(arrays["camera.distortion"][present]).all():
        fail("camera.distortion", "non-finite value in a present camera")
