"""Batched risk synthesis: ``synthesize(scenes, ...) -> SynthBatch``.

For every scene, K candidates per category are estimated, solved as Frenet
polynomials, mapped to Cartesian kinematics and checked against every rule in
one compiled call (``jit`` of two stages, trajectories then rules, each a loop
over small ``vmap``-ed groups of scenes; candidates, agents and time are array
axes, never Python loops). A candidate is kept where its
intended category is the primary label the rules find and it is feasible;
everything else is counted by reason.

The scene axis can be sharded over local devices (``devices=``): the batch is
padded to a multiple of the device count and laid out with a ``NamedSharding``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np

from drivemrp.sim.synthesis.frenet import frenet_to_cartesian
from drivemrp.sim.geometry import body_boxes, corners_from_cos_sin
from drivemrp.sim.synthesis.polynomials import evaluate
from drivemrp.sim.rules.collision import any_contact_exhaustive, check_collisions
from drivemrp.sim.rules.collision_class import collision_verdict, footprint_in_several_lanes, labelled_class_mask
from drivemrp.sim.rules.drivable_area import check_drivable_area
from drivemrp.sim.rules.feasibility import Infeasible, check_feasibility
from drivemrp.risk_labels import LABEL_NAMES, RiskLabel
from drivemrp.sim.rules.labels import label_flags, primary_label
from drivemrp.sim.rules.lane_crossing import check_line_crossings
from drivemrp.sim.rules.longitudinal import check_longitudinal
from drivemrp.sim.rules.results import CollisionVerdict, Contacts, result_columns
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import Scene
from drivemrp.sim.synthesis.prepare import PreparedScenes, SkipReason, prepare_scenes, raster_geometry
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.targets import estimate_targets
from drivemrp.sim.synthesis.sample_values import SynthSample, check_sample_arrays

TRAJECTORY_FIELDS = ("x_m", "y_m", "heading_rad", "speed_mps", "accel_lon_mps2", "accel_lat_mps2",
                     "jerk_lon_mps3", "curvature_per_m")


def _scene_trajectories(p: PreparedScenes, key, *, config: SimulatorConfig):
    """Stage 1 for one scene: targets -> Frenet polynomials -> Cartesian kinematics and footprint centres.

    Returns dict: the target fields (5K,), ``s`` / ``d`` (5K, F + 1) position and lateral offset,
    ``kin.*`` (5K, F + 1) kinematics with the heading's cos / sin and the footprint centre.
    """
    horizon = p.future_time[-1]
    step_m = config.reference.step_m
    targets = estimate_targets(p, key, config=config.categories, step_m=step_m, horizon_s=horizon)
    times = jnp.concatenate([jnp.zeros(1), p.future_time])                           # (F + 1,)
    s = evaluate(targets["s_coeffs"], targets["s_duration"], times)
    d = evaluate(targets["d_coeffs"], targets["d_duration"], times)
    kin = frenet_to_cartesian(p.ref_xy, p.ref_heading, p.ref_curvature, step_m, s, d)  # each (N, F + 1)
    heading = kin["heading_rad"]
    kin["cos_heading"], kin["sin_heading"] = jnp.cos(heading), jnp.sin(heading)
    kin["centre_x_m"] = kin["x_m"] + p.ego_rear_to_center * kin["cos_heading"]
    kin["centre_y_m"] = kin["y_m"] + p.ego_rear_to_center * kin["sin_heading"]
    return {**{k: targets[k] for k in ("intent", "target_ok", "target_agent", "target_time_s", "logged_future")},
            "s": s[0], "d": d[0], **{f"kin.{k}": v for k, v in kin.items()}}


def several_lanes_per_step(p: PreparedScenes, s, d, heading, step_departure_m, *, config: SimulatorConfig,
                           rules: RulesConfig):
    """(N, F): the ego in several lanes or off the drivable area at each future step (for the collision classes),
    from its Frenet ``s``, ``d`` and ``heading`` (N, F + 1) and the drivable rule's per-step departure (N, F)."""
    count = p.ref_heading.shape[-1]
    index = jnp.clip(jnp.round(s[:, 1:] / config.reference.step_m), 0, count - 1).astype(jnp.int32)
    relative = heading[:, 1:] - jnp.asarray(p.ref_heading).at[index].get(mode="promise_in_bounds")
    curvature = jnp.asarray(p.ref_curvature).at[index].get(mode="promise_in_bounds")
    lanes = footprint_in_several_lanes(d[:, 1:], relative, curvature,
                                       rear_to_center_m=p.ego_rear_to_center, length_m=p.ego_length,
                                       width_m=p.ego_width, lane_width_m=p.lane_width)
    return lanes | (step_departure_m > rules.drivable_tolerance_m)


def classified_collisions(p: PreparedScenes, contacts: Contacts, future: dict, several_lanes, *,
                          rules: RulesConfig) -> tuple[CollisionVerdict, dict]:
    """:func:`check_collisions`' contacts with their nuPlan classes and the labelled verdict (one scene): the
    verdict, and the columns of both as the record holds them (``collision.*``; the verdict's contact wins).

    ``future``: the ego's kinematics (N, F) after t0 (``x_m``, ``y_m``, ``centre_x_m``, ``centre_y_m``,
    ``cos_heading``, ``sin_heading``, ``speed_mps``); ``several_lanes`` (N, F) from :func:`several_lanes_per_step`.
    """
    ego = {"rear_x": future["x_m"], "rear_y": future["y_m"], "x": future["centre_x_m"], "y": future["centre_y_m"],
           "cos": future["cos_heading"], "sin": future["sin_heading"], "speed_mps": future["speed_mps"],
           "half_length": p.ego_length / 2, "half_width": p.ego_width / 2}
    verdict = collision_verdict(contacts.slot_agent, contacts.slot_first_step, ego, p.agent_box, p.agent_speed, p.agent_type,
                                margin_m=rules.collision_margin_m,
                                labelled=labelled_class_mask(rules.collision_label_classes),
                                several_lanes_at=lambda steps: jnp.take_along_axis(several_lanes, steps, axis=1))
    columns = result_columns("collision", contacts, skip=("slot_agent", "slot_first_step", "prefilter_bound_m"))
    return verdict, {**columns, **result_columns("collision", verdict)}


def _scene_rules(p: PreparedScenes, stage1: dict, *, config: SimulatorConfig, rules: RulesConfig, dt_s: float):
    """Stage 2 for one scene: every rule, the labels and the features of stage 1's candidates (5K, ...)."""
    kin = {k.removeprefix("kin."): v for k, v in stage1.items() if k.startswith("kin.")}
    s, d = stage1["s"], stage1["d"]
    heading = kin["heading_rad"]
    # Corners from the stored cos / sin: a few multiply-adds that fuse into each rule reading them.
    corners = corners_from_cos_sin(kin["centre_x_m"], kin["centre_y_m"], kin["cos_heading"], kin["sin_heading"],
                                   p.ego_length, p.ego_width, xp=jnp)                   # (N, F + 1, 4, 2)
    length = jnp.broadcast_to(p.ego_length, heading.shape)
    width = jnp.broadcast_to(p.ego_width, heading.shape)
    ego_box = jnp.stack([kin["centre_x_m"], kin["centre_y_m"], heading, length, width], -1)  # (N, F + 1, 5)
    future = {name: value[:, 1:] for name, value in kin.items()}

    contacts = check_collisions(ego_box[:, 1:], p.agent_box, p.agent_valid, margin_m=rules.collision_margin_m,
                                top_k=config.collision_top_k_agents, report_saturation=True,
                                ego_cos_sin=(future["cos_heading"], future["sin_heading"]))
    x0, y0, resolution = raster_geometry(config)
    drivable = check_drivable_area(p.drivable_distance, corners[:, 1:], origin_xy=(x0, y0), resolution_m=resolution,
                                   tolerance_m=rules.drivable_tolerance_m)
    several_lanes = several_lanes_per_step(p, s, d, heading, drivable.step_departure_m, config=config,
                                           rules=rules)
    collision, collision_columns = classified_collisions(p, contacts, future, several_lanes, rules=rules)
    longitudinal = check_longitudinal(future["accel_lon_mps2"], dt_s=dt_s,
                                      max_accel_mps2=rules.max_longitudinal_accel_mps2,
                                      min_accel_mps2=rules.min_longitudinal_accel_mps2,
                                      min_duration_s=rules.accel_min_duration_s)
    crossing = check_line_crossings(corners, s, p.bin_segments, p.bin_types, bin_m=config.map_index.line_bin_m)
    feasibility = check_feasibility(future, future["progress_rate_mps"],
                                    max_accel_mps2=rules.feasible_max_accel_mps2,
                                    max_jerk_mps3=rules.feasible_max_jerk_mps3,
                                    max_curvature_per_m=rules.feasible_max_curvature_per_m,
                                    allow_reversing=rules.allow_reversing)
    flags = label_flags(collision.collision, crossing.crossed | drivable.departed,
                        longitudinal.abnormal_deceleration, longitudinal.abnormal_acceleration)
    label = primary_label(flags)
    speed = kin["speed_mps"]
    features = {"speed_initial_mps": speed[:, 0], "speed_min_mps": speed.min(-1), "speed_max_mps": speed.max(-1),
                "speed_final_mps": speed[:, -1], "max_lateral_offset_m": jnp.abs(d - p.ego_d0).max(-1),
                "final_lateral_offset_m": d[:, -1] - p.ego_d0, "heading_change_rad": heading[:, -1] - heading[:, 0],
                "distance_travelled_m": s[:, -1] - s[:, 0]}
    return {"intent": stage1["intent"], "target_ok": stage1["target_ok"] & p.ok,
            "target_agent": stage1["target_agent"], "target_time_s": stage1["target_time_s"],
            "logged_future": stage1["logged_future"],
            "label": label, "flags": flags, "feasible": feasibility.feasible,
            "infeasible_reason": feasibility.reason,
            **collision_columns, **result_columns("longitudinal", longitudinal), **result_columns("line", crossing),
            **result_columns("drivable", drivable, skip=("step_departure_m",)),
            **result_columns("feasibility", feasibility, skip=("feasible", "reason")),
            **{f"feature.{k}": v for k, v in features.items()},
            **{f"trajectory.{k}": future[k] for k in TRAJECTORY_FIELDS}}


def _scene_kernel(p: PreparedScenes, key, *, config: SimulatorConfig, rules: RulesConfig, dt_s: float):
    """All candidates of one scene: targets -> trajectories -> rules -> labels. Arrays (5K, ...)."""
    return _scene_rules(p, _scene_trajectories(p, key, config=config), config=config, rules=rules, dt_s=dt_s)


_SCENES_PER_GROUP = 2


@functools.lru_cache(maxsize=16)
def compiled_kernel(config: SimulatorConfig, rules: RulesConfig, dt_s: float):
    """The jitted batch kernel: (PreparedScenes (B,), keys (B, 2)) -> dict of (B, 5K, ...) arrays."""
    trajectories = functools.partial(_scene_trajectories, config=config)
    check = functools.partial(_scene_rules, config=config, rules=rules, dt_s=dt_s)

    def batch_kernel(prepared, keys):
        # Scenes go through in small vmapped groups: the working set of one group stays in cache, which
        # is faster on CPU than one vmap over the whole batch (same results). The two stages are two
        # loops: a loop's output is materialised, so the rules read the trajectories from memory instead
        # of each rule re-deriving the Frenet mapping inside its own fusion (XLA on CPU would, and the
        # optimization barrier does not stop it there).
        stage1 = jax.lax.map(lambda item: trajectories(*item), (prepared, keys), batch_size=_SCENES_PER_GROUP)
        return jax.lax.map(lambda item: check(*item), (prepared, stage1), batch_size=_SCENES_PER_GROUP)

    return jax.jit(batch_kernel)


@dataclasses.dataclass
class SynthBatch:
    """Kept samples of a synthesis call. Arrays have a leading sample axis N; ``arrays['trajectory.*']``
    are (N, F) at ``future_time_s`` (F,). ``stats`` counts generated / kept / dropped by reason per category."""

    arrays: dict[str, np.ndarray]
    scene_ids: list[str]
    future_time_s: np.ndarray
    stats: dict
    scene_skip_reasons: list[str | None] | None = None   # per scene of the call: why it was skipped, None if not

    def __len__(self) -> int:
        return len(self.scene_ids)

    def sample(self, index: int) -> SynthSample:
        """Sample ``index`` as a typed record (see :mod:`drivemrp.sim.synthesis.sample_values`)."""
        return SynthSample.from_arrays(self.arrays, index)


def _shard(prepared: PreparedScenes, keys, devices):
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.asarray(devices), ("scenes",))
    sharding = NamedSharding(mesh, PartitionSpec("scenes"))
    return jax.device_put(prepared, sharding), jax.device_put(keys, sharding)


def _pad_batch(prepared: PreparedScenes, keys, size: int):
    """Pad the scene axis to ``size`` with copies of the last scene marked not ok (never kept)."""
    batch = int(np.shape(prepared.ok)[0])
    pad = size - batch
    if pad <= 0:
        return prepared, keys
    prepared = jax.tree_util.tree_map(lambda leaf: np.concatenate([leaf, np.repeat(leaf[-1:], pad, axis=0)]),
                                      prepared)
    prepared = prepared.replace(ok=np.concatenate([np.asarray(prepared.ok[:batch]), np.zeros(pad, bool)]))
    return prepared, np.concatenate([keys, np.repeat(keys[-1:], pad, axis=0)])


def run_kernel(prepared: PreparedScenes, keys, config: SimulatorConfig, rules: RulesConfig, dt_s: float,
               devices=None, pad_to: int | None = None) -> dict[str, np.ndarray]:
    """Run the compiled kernel, optionally sharded over ``devices``; returns NumPy arrays (B, 5K, ...).

    ``pad_to`` pads the scene axis to a fixed size so that batches of varying size share one compilation.
    """
    batch = int(np.shape(prepared.ok)[0])
    size = max(batch, pad_to or 0)
    if devices is not None and len(devices) > 1:
        size += (-size) % len(devices)
    prepared, keys = _pad_batch(prepared, keys, size)
    if devices is not None and len(devices) > 1:
        prepared, keys = _shard(prepared, keys, devices)
    out = compiled_kernel(config, rules, dt_s)(prepared, keys)
    # Copies: NumPy views of device buffers are read-only, and the logged futures are written in later.
    return {name: np.array(value[:batch]) for name, value in out.items()}


def scene_keys(seed: int, scene_ids: list[str]) -> np.ndarray:
    """One PRNG key per scene from (seed, scene id): a scene's candidates never depend on its batch."""
    import zlib

    return np.stack([np.asarray(jax.random.key_data(jax.random.fold_in(jax.random.PRNGKey(seed),
                                                                       zlib.crc32(sid.encode()) & 0x7FFFFFFF)))
                     for sid in scene_ids])


def synthesize(scenes: Scene, config: SimulatorConfig, rules: RulesConfig, *, seed: int,
               scene_ids: list[str] | None = None, devices=None, pad_to: int | None = None,
               logged_only: bool = False, prepared: PreparedScenes | None = None) -> SynthBatch:
    """Synthesize and auto-label risk candidates for a batch of scenes (batch shape ``(B,)``).

    ``logged_only`` keeps only the scenes' logged drives, scored as driven, whatever their label (feasible
    ones): a real-world risk set. ``prepared``: a :func:`prepare_scenes` result of these scenes to reuse."""
    (batch,) = scenes.batch_shape
    scene_ids = scene_ids or [f"scene-{i}" for i in range(batch)]
    prepared = prepared if prepared is not None else prepare_scenes(scenes, config, rules)
    time_s = np.asarray(scenes.time_s[0])
    dt_s = float(time_s[1] - time_s[0])
    out = run_kernel(prepared, scene_keys(seed, scene_ids), config, rules, dt_s, devices, pad_to)
    verdicts = score_logged_futures(scenes, prepared, out, config, rules, scene_ids)
    batch = collect(out, prepared, scene_ids, time_s[scenes.current_index + 1:], margin_m=rules.collision_margin_m,
                    logged_only=logged_only)
    batch.stats["logged_future"] = _logged_counts(verdicts)
    batch.stats["logged_verdicts"] = verdicts
    return batch


def score_logged_futures(scenes: Scene, prepared: PreparedScenes, out: dict[str, np.ndarray], config: SimulatorConfig,
                         rules: RulesConfig, scene_ids: list[str]) -> list[dict | None]:
    """Put each scene's logged future, scored exactly as driven (:mod:`drivemrp.sim.scoring`: its poses and
    headings, no refit), in its first candidate slot of ``out`` (B, 5K, ...); ``collect`` keeps it where it is
    no risk and feasible, like any candidate. Returns each scene's verdict (None: no whole logged future)."""
    from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories

    logged = np.asarray(prepared.logged_ok)
    if not logged.any():
        return [None] * len(logged)
    ego = scenes.ego
    future_t = np.asarray(scenes.time_s[0], np.float64)[scenes.current_index + 1:]
    given = GivenTrajectories(time_s=future_t, x_m=np.nan_to_num(np.asarray(ego.future_x_m, np.float64))[:, None],
                              y_m=np.nan_to_num(np.asarray(ego.future_y_m, np.float64))[:, None],
                              heading_rad=np.unwrap(np.nan_to_num(np.asarray(ego.future_heading_rad, np.float64)),
                                                    axis=-1)[:, None])
    # A scene without a whole log is scored on zeros (a car at rest) and ignored below.
    given = dataclasses.replace(given, x_m=np.where(logged[:, None, None], given.x_m, 0.0),
                                y_m=np.where(logged[:, None, None], given.y_m, 0.0),
                                heading_rad=np.where(logged[:, None, None], given.heading_rad, 0.0))
    scores = score_trajectories(scenes, given, rules=rules, config=config, scene_ids=scene_ids, prepared=prepared)
    verdicts: list[dict | None] = []
    for b, has_log in enumerate(logged):
        if not has_log:
            verdicts.append(None)
            continue
        for name, column in scores.arrays.items():
            if name in out and name not in ("intent", "target_ok", "target_agent", "target_time_s", "logged_future"):
                out[name][b, 0] = column[b]
        flags = [LABEL_NAMES[label] for label in RiskLabel if label and scores.arrays["flags"][b, label]]
        verdicts.append({"scene_id": scene_ids[b], "label": LABEL_NAMES[RiskLabel(int(scores.arrays["label"][b]))],
                         "flags": flags, "feasible": bool(scores.arrays["feasible"][b]),
                         "infeasible": scores.infeasible_reasons(b, rules)})
    return verdicts


def _logged_counts(verdicts: list[dict | None]) -> dict:
    """How the scenes' logged futures fared: scored, feasible, by label (kept = no risk and feasible)."""
    scored = [v for v in verdicts if v is not None]
    counts = Counter(f"label {v['label']}" for v in scored if v["feasible"])
    counts.update(scored=len(scored), infeasible=sum(not v["feasible"] for v in scored),
                  kept=sum(v["feasible"] and v["label"] == "no_risk" for v in scored))
    return dict(counts)


def _contacts_past_prefilter(out: dict[str, np.ndarray], prepared: PreparedScenes, keep: np.ndarray,
                             margin_m: float) -> np.ndarray:
    """(B, C) bool: the kept candidates whose no-contact verdict the pre-filter could not vouch for and that an
    exhaustive check of every agent finds in contact. Dropped, not relabelled: the contact's class (and so the
    label) is the kernel's to give. A few per thousand in queues, none in most scenes."""
    missed = np.zeros(keep.shape, bool)
    b, c = np.nonzero(keep & out["collision.prefilter_saturated"])
    if not len(b):
        return missed
    ego_box = body_boxes(out["trajectory.x_m"][b, c], out["trajectory.y_m"][b, c], out["trajectory.heading_rad"][b, c],
                         length_m=np.asarray(prepared.ego_length)[b, None],
                         width_m=np.asarray(prepared.ego_width)[b, None],
                         rear_axle_to_center_m=np.asarray(prepared.ego_rear_to_center)[b, None])    # (R, F, 5)
    missed[b, c] = any_contact_exhaustive(ego_box, np.asarray(prepared.agent_box)[b], np.asarray(prepared.agent_valid)[b],
                                          margin_m=margin_m)
    return missed


def collect(out: dict[str, np.ndarray], prepared: PreparedScenes, scene_ids: list[str],
            future_time_s: np.ndarray, *, margin_m: float, logged_only: bool = False) -> SynthBatch:
    """Keep the samples whose intent is their primary label and that are feasible (with ``logged_only``: the
    feasible logged drives, any label); count the rest."""
    batch, candidates = out["intent"].shape
    scene_index = np.repeat(np.arange(batch), candidates).reshape(batch, candidates)
    candidate_index = np.tile(np.arange(candidates), (batch, 1))
    scene_ok = np.asarray(prepared.ok)[:, None]
    keep = out["target_ok"] & out["feasible"] & (out["label"] == out["intent"]) & scene_ok
    if logged_only:
        keep = out["logged_future"] & out["feasible"] & scene_ok
    missed = _contacts_past_prefilter(out, prepared, keep, margin_m)
    keep = keep & ~missed
    stats: dict = {"scenes": batch, "scenes_skipped": {}, "generated": Counter(), "kept": Counter(),
                   "dropped": Counter()}
    for reason in SkipReason:
        count = int((np.asarray(prepared.skip_reason) == reason).sum())
        if reason != SkipReason.OK and count:
            stats["scenes_skipped"][reason.name.lower()] = count
    for category in RiskLabel:
        name = LABEL_NAMES[category]
        mine = (out["intent"] == category) & scene_ok
        stats["generated"][name] = int(mine.sum())
        stats["kept"][name] = int((mine & keep).sum())
        no_target = mine & ~out["target_ok"]
        stats["dropped"][f"{name}: no reachable target"] = int(no_target.sum())
        for reason in Infeasible:
            if reason != Infeasible.FEASIBLE:
                count = int((mine & out["target_ok"] & (out["infeasible_reason"] == reason)).sum())
                stats["dropped"][f"{name}: infeasible {reason.name.lower()}"] = count
        for label in RiskLabel:
            if label != category:
                count = int((mine & out["target_ok"] & out["feasible"] & (out["label"] == label)).sum())
                stats["dropped"][f"{name}: rules found {LABEL_NAMES[label]}"] = count
        stats["dropped"][f"{name}: contact past the pre-filter"] = int((mine & missed).sum())
    stats["dropped"] = Counter({k: v for k, v in stats["dropped"].items() if v})
    # Kept samples whose collision verdict the pre-filter cannot vouch for (see rules/collision.py; the
    # flag is stored per sample as collision.prefilter_saturated).
    stats["kept_with_saturated_collision_prefilter"] = int((keep & out["collision.prefilter_saturated"]).sum())
    rows = keep.reshape(-1)
    arrays = {name: value.reshape((batch * candidates,) + value.shape[2:])[rows] for name, value in out.items()}
    arrays["scene_index"] = scene_index.reshape(-1)[rows]
    arrays["candidate_index"] = candidate_index.reshape(-1)[rows]
    track_ids = np.asarray(prepared.agent_track_id)
    for key in ("collision.closest_agent", "collision.collision_agent"):
        agent = arrays[key]
        arrays[key.replace("_agent", "_track_id")] = np.where(
            agent >= 0, track_ids[arrays["scene_index"], np.maximum(agent, 0)], -1)
    stats = {k: dict(v) if isinstance(v, Counter) else v for k, v in stats.items()}
    check_sample_arrays(arrays, "the simulator's output")
    skip = np.asarray(prepared.skip_reason)
    return SynthBatch(arrays=arrays, scene_ids=[scene_ids[i] for i in arrays["scene_index"]],
                      future_time_s=np.asarray(future_time_s), stats=stats,
                      scene_skip_reasons=[None if s == SkipReason.OK else SkipReason(int(s)).name.lower()
                                          for s in skip])
