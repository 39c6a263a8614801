"""``score_trajectories(scenes, trajectories) -> TrajectoryScores``: any ego trajectory scored exactly as given.

Trajectories are rear-axle poses in each scene's ego frame at t0 (x forward, y left; ``drivemrp.sim.scene``),
on one time grid per call (seconds after t0, increasing, any spacing). How the poses become the rules' grid
and kinematics is :mod:`.kinematics`: an interpolating cubic spline (every given pose is kept exactly),
Savitzky-Golay derivatives, the heading as given or from the path with a standstill guard; no polynomial is
fitted to them. A grid that starts after t0 is joined to the ego's t0 pose (and, with ``use_history``, to its
logged history, so the t0 derivatives see the real past); a grid that ends before the rules' horizon is
scored on the steps it covers, and says so (``scored_steps``, ``scored_horizon_s``).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABEL_NAMES, RiskLabel
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.rules.feasibility import Infeasible
from drivemrp.sim.scene.model import Scene
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.scoring.kinematics import (MAX_MAPPED_SAMPLES, fine_grid_start, kinematic_maps,
                                              mapped_kinematic_maps, resample_to_grid)
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.prepare import PreparedScenes, SkipReason, prepare_scenes
from drivemrp.sim.synthesis.sample_values import SynthSample

_EPS_S = 1e-6


@dataclasses.dataclass(frozen=True)
class GivenTrajectories:
    """Ego rear-axle poses as given: ``B`` scenes x ``N`` candidates x ``T`` samples, in each scene's ego frame.

    ``time_s`` (T,) is shared and increasing; ``x_m``, ``y_m`` (B, N, T); ``heading_rad`` and ``speed_mps``
    (B, N, T) are optional (None: read from the path).
    """

    time_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray | None = None
    speed_mps: np.ndarray | None = None

    def check(self, where: str = "trajectories") -> None:
        """Raise DriveMRPError naming the first problem: shapes, NaN, a time grid that does not increase."""
        t = np.asarray(self.time_s, np.float64)
        if t.ndim != 1 or len(t) < 2:
            raise DriveMRPError(f"{where}: time_s has shape {t.shape}; expected (T,) with T >= 2")
        if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
            raise DriveMRPError(f"{where}: time_s must be finite and strictly increasing; got {t.tolist()}")
        shape = np.shape(self.x_m)
        if len(shape) != 3 or shape[-1] != len(t):
            raise DriveMRPError(f"{where}: x_m has shape {shape}; expected (scenes, candidates, {len(t)})")
        for name in ("x_m", "y_m", "heading_rad", "speed_mps"):
            value = getattr(self, name)
            if value is None:
                continue
            if np.shape(value) != shape:
                raise DriveMRPError(f"{where}: {name} has shape {np.shape(value)}; expected {shape}")
            bad = ~np.isfinite(np.asarray(value, np.float64))
            if bad.any():
                b, n, k = np.argwhere(bad)[0]
                raise DriveMRPError(f"{where}: {name} is not finite at scene {b}, candidate {n}, t={t[k]:g} s")


@dataclasses.dataclass
class TrajectoryScores:
    """Every candidate's verdict. ``arrays``: columns with a leading row axis (scene-major, ``B * N`` rows):
    the synthesis kernel's columns (``label``, ``flags``, ``collision.*`` ...; see
    :mod:`drivemrp.sim.synthesis.sample_values`) plus ``scored_steps`` and ``reversing``.
    ``future_time_s`` (F,) is the rules' grid; ``scene_skip_reasons`` per scene (None: scored)."""

    arrays: dict[str, np.ndarray]
    scene_ids: list[str]
    future_time_s: np.ndarray
    scene_skip_reasons: list[str | None]
    num_candidates: int

    def __len__(self) -> int:
        return len(self.arrays["label"])

    @property
    def labels(self) -> np.ndarray:
        """(B, N) primary RiskLabel per candidate."""
        return self.arrays["label"].reshape(-1, self.num_candidates)

    def sample(self, row: int) -> SynthSample:
        return SynthSample.from_arrays(self.arrays, row)

    def scored_horizon_s(self, row: int) -> float:
        steps = int(self.arrays["scored_steps"][row])
        return float(self.future_time_s[steps - 1]) if steps else 0.0

    def infeasible_reasons(self, row: int, rules: RulesConfig) -> list[str]:
        """Every physical limit the candidate breaks, in words (empty when feasible)."""
        a = self.arrays
        reasons = []
        if a["feasibility.max_abs_accel_mps2"][row] > rules.feasible_max_accel_mps2:
            reasons.append(f"total acceleration {a['feasibility.max_abs_accel_mps2'][row]:.1f} m/s2 > "
                           f"{rules.feasible_max_accel_mps2}")
        if a["feasibility.max_jerk_mps3"][row] > rules.feasible_max_jerk_mps3:
            reasons.append(f"jerk {a['feasibility.max_jerk_mps3'][row]:.1f} m/s3 > {rules.feasible_max_jerk_mps3}")
        if a["feasibility.max_curvature_per_m"][row] > rules.feasible_max_curvature_per_m:
            reasons.append(f"curvature {a['feasibility.max_curvature_per_m'][row]:.3f} 1/m > "
                           f"{rules.feasible_max_curvature_per_m}")
        if a["reversing"][row] and not rules.allow_reversing:
            reasons.append("reverses")
        return reasons


def _source_grid(scenes: Scene, given: GivenTrajectories, scoring: ScoringConfig):
    """The samples the kinematics read, per scene and candidate: the ego's history or t0 pose first where the
    given grid starts later. Returns (times (Ts,), x, y, heading or None, speed or None), each (B, N, Ts)."""
    t = np.asarray(given.time_s, np.float64)
    current = scenes.current_index
    scene_t = np.asarray(scenes.time_s, np.float64)                                          # (B, T_all)
    B, N, _ = np.shape(given.x_m)
    ego = scenes.ego
    history_valid = np.asarray(ego.valid).all(-1)                                            # (B,)
    use_history = scoring.use_history and bool(history_valid.all())
    if use_history:
        before = np.flatnonzero(scene_t[0, :current + 1] < t[0] - _EPS_S)
    elif t[0] > _EPS_S:
        before = np.array([current])                                                        # t0 alone
    else:
        before = np.array([], int)

    def joined(history_field, given_field):
        head = np.broadcast_to(np.asarray(history_field, np.float64)[:, None, before], (B, N, len(before)))
        return np.concatenate([head, np.asarray(given_field, np.float64)], -1)

    times = np.concatenate([scene_t[0, before], t])
    x, y = joined(ego.x_m, given.x_m), joined(ego.y_m, given.y_m)
    heading = speed = None
    if given.heading_rad is not None:
        heading = np.unwrap(joined(ego.heading_rad, given.heading_rad), axis=-1)
    if given.speed_mps is not None:
        speed = joined(np.hypot(ego.vx_mps, ego.vy_mps), given.speed_mps)
    return times, x, y, heading, speed


_MAX_SPEED_MPS = 40.0   # a pose given only after t0 may be this fast from the ego before it


def start_offset_m(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """How far trajectories ``(..., T)`` at ``t_s (T,)`` are from the ego's rear axle at t0: interpolated at
    t0 when the grid spans it; for a grid that starts later, how much farther the first pose is than a car at
    40 m/s could have gone (0 when it could); inf for a grid that ends before t0."""
    t = np.asarray(t_s, np.float64)
    if t[-1] < -_EPS_S:
        return np.full(np.shape(x_m)[:-1], np.inf)
    if t[0] > _EPS_S:
        return np.maximum(np.hypot(x_m[..., 0], y_m[..., 0]) - _MAX_SPEED_MPS * t[0], 0.0)
    k = int(np.clip(np.searchsorted(t, 0.0), 1, len(t) - 1))
    w = (0.0 - t[k - 1]) / (t[k] - t[k - 1])
    return np.hypot(x_m[..., k - 1] * (1 - w) + x_m[..., k] * w, y_m[..., k - 1] * (1 - w) + y_m[..., k] * w)


def score_trajectories(scenes: Scene, trajectories: GivenTrajectories, *, rules: RulesConfig | None = None,
                       config: SimulatorConfig | None = None, scoring: ScoringConfig | None = None,
                       scene_ids: list[str] | None = None, prepared: PreparedScenes | None = None) -> TrajectoryScores:
    """Score ``N`` given trajectories on each of ``B`` scenes (batch shape ``(B,)``) with every rule.

    ``config`` supplies the map indexes (reference line, line bins, drivable raster); ``prepared`` reuses a
    :func:`prepare_scenes` result of the same scenes. Raises DriveMRPError for bad input, naming it.
    """

    from drivemrp.sim.scoring.kernel import compiled_score_kernel

    rules, config, scoring = rules or RulesConfig(), config or SimulatorConfig(), scoring or ScoringConfig()
    trajectories.check()
    (B,) = scenes.batch_shape
    if np.shape(trajectories.x_m)[0] != B:
        raise DriveMRPError(f"trajectories: {np.shape(trajectories.x_m)[0]} scenes of candidates for {B} scenes")
    scene_ids = scene_ids or [f"scene-{i}" for i in range(B)]
    if B & (B - 1):
        return _padded_to_power_of_two(scenes, trajectories, scene_ids, prepared, rules=rules, config=config,
                                       scoring=scoring)
    whole_history = np.asarray(scenes.ego.valid).all(-1)
    if scoring.use_history and whole_history.any() and not whole_history.all():
        # Scenes with and without a whole history take different source grids: score them apart, so that a
        # scene's verdict never depends on the batch it came in.
        return _score_apart(scenes, trajectories, whole_history, rules=rules, config=config, scoring=scoring,
                            scene_ids=scene_ids, prepared=prepared)
    scene_t = np.asarray(scenes.time_s[0], np.float64)
    current = scenes.current_index
    dt_s = float(scene_t[current + 1] - scene_t[current])
    future_t = scene_t[current + 1:]
    times, x, y, heading, speed = _source_grid(scenes, trajectories, scoring)
    offsets = start_offset_m(trajectories.time_s, np.asarray(trajectories.x_m, np.float64),
                             np.asarray(trajectories.y_m, np.float64))
    far = np.argwhere(offsets > scoring.max_start_offset_m)
    if len(far):
        b, n = far[0]
        raise DriveMRPError(f"trajectories: scene {scene_ids[b]} candidate {n} is {offsets[b, n]:.2f} m from the "
                            f"ego's rear axle at t0 (more than max_start_offset_m={scoring.max_start_offset_m}); "
                            f"poses must be in the scene's ego frame at t0 (or converted from the global frame)")
    first_step = int(np.ceil(times[0] / dt_s - 1e-3))   # grid times carry float32 error
    last_step = min(len(future_t), int(np.floor(times[-1] / dt_s + 1e-3)))
    if last_step < 1:
        raise DriveMRPError(f"trajectories: the time grid ends at {times[-1]:g} s, before the first rules step "
                            f"({future_t[0]:g} s)")
    # The derivatives are filtered over the fine grid (history included, as far back as the rows from t0 on
    # read), then only t0 and the future steps are kept (the rules read nothing earlier).
    start = fine_grid_start(first_step, dt_s, scoring.smoothing_window_s)
    fine_t = np.arange(start, last_step + 1) * dt_s
    given, shared = _on_fine_grid(times, fine_t, -start, x, y, heading, speed, dt_s, scoring)
    whole = prepared if prepared is not None else prepare_scenes(scenes, config, rules)
    prepared = _trim_edges(whole)
    kernel = compiled_score_kernel(config, rules, scoring, dt_s, last_step)
    out = {name: np.asarray(value) for name, value in kernel(prepared, given, shared).items()}
    scores = _collect(out, prepared, scene_ids, future_t)
    return _exact_where_saturated(scores, scenes, trajectories, whole, rules=rules, config=config, scoring=scoring)


def _exact_where_saturated(scores: TrajectoryScores, scenes, trajectories: GivenTrajectories, prepared, *, rules,
                           config, scoring: ScoringConfig) -> TrajectoryScores:
    """The candidates whose collision pre-filter saturated (more road users within its bound than
    ``top_k_agents``: the one it would hit may be past them) scored again against every road user, their values
    put in place of the first pass's (the flag stays set: it says the verdict came from that second pass)."""
    num_agents = int(np.shape(scenes.agents.x_m)[1])
    flagged = np.flatnonzero(scores.arrays["collision.prefilter_saturated"])
    if not len(flagged) or scoring.top_k_agents >= num_agents or not scoring.exact_where_saturated:
        return scores
    N = scores.num_candidates
    scene_rows = np.unique(flagged // N)
    sub_scenes, sub_given, sub_prepared = _rows_of(scenes, trajectories, prepared, scene_rows)
    exact = score_trajectories(sub_scenes, sub_given, rules=rules, config=config, prepared=sub_prepared,
                               scoring=dataclasses.replace(scoring, top_k_agents=num_agents),
                               scene_ids=[scores.scene_ids[b] for b in scene_rows])
    position = {int(b): k for k, b in enumerate(scene_rows)}
    source = np.array([position[int(r // N)] * N + int(r % N) for r in flagged])
    arrays = dict(scores.arrays)
    for name, values in exact.arrays.items():
        if name in ("scene_index", "candidate_index", "collision.prefilter_saturated"):
            continue
        arrays[name] = arrays[name].copy()
        arrays[name][flagged] = values[source]
    return dataclasses.replace(scores, arrays=arrays)


def _on_fine_grid(times, fine_t, kept_from: int, x, y, heading, speed, dt_s: float, scoring: ScoringConfig):
    """The kernel's inputs: positions and the maps that read kinematics from them (see :mod:`.kinematics`),
    headings and speeds at the kept rows. Few samples: the given ones with the spline folded into the maps;
    many: the values resampled here and the derivative maps alone."""
    import jax.numpy as jnp

    window_s, order = scoring.smoothing_window_s, scoring.smoothing_polyorder
    if len(times) <= MAX_MAPPED_SAMPLES:
        maps, at_kept = mapped_kinematic_maps(tuple(times.tolist()), tuple(fine_t.tolist()), kept_from, dt_s,
                                              window_s, order)
        given = {"x_m": x.astype(np.float32), "y_m": y.astype(np.float32)}

        def kept(values):
            return (values @ at_kept.T).astype(np.float32)
    else:
        maps = kinematic_maps(len(fine_t), kept_from, dt_s, window_s, order)
        given = {"x_m": resample_to_grid(times, x, fine_t).astype(np.float32),
                 "y_m": resample_to_grid(times, y, fine_t).astype(np.float32)}

        def kept(values):
            return resample_to_grid(times, values, fine_t[kept_from:]).astype(np.float32)
    if heading is not None:
        given["heading_rad"] = kept(heading)
    if speed is not None:
        given["speed_mps"] = kept(speed)
    return given, {"maps": jnp.asarray(maps)}


def _rows_of(scenes, trajectories: GivenTrajectories, prepared, index: np.ndarray):
    """The scenes ``index`` (K,) of a batch with their trajectories and preparation (repeats allowed)."""
    import jax

    pick = functools.partial(lambda leaf, i: leaf[i], i=index)
    given = GivenTrajectories(time_s=trajectories.time_s, **{
        name: None if getattr(trajectories, name) is None else np.asarray(getattr(trajectories, name))[index]
        for name in ("x_m", "y_m", "heading_rad", "speed_mps")})
    return (jax.tree_util.tree_map(pick, scenes), given,
            None if prepared is None else jax.tree_util.tree_map(pick, prepared))


def _padded_to_power_of_two(scenes, trajectories: GivenTrajectories, scene_ids, prepared, **settings) -> TrajectoryScores:
    """:func:`score_trajectories` on the batch padded with copies of its first scene to a power of two, the copies
    dropped: batches of a few sizes share the kernel's compilations (tracing and lowering it again costs
    seconds per new size; a scene's scores do not depend on the rest of its batch)."""
    B = len(scene_ids)
    padded = np.concatenate([np.arange(B), np.zeros((1 << (B - 1).bit_length()) - B, np.int64)])
    some_scenes, given, some_prepared = _rows_of(scenes, trajectories, prepared, padded)
    scores = score_trajectories(some_scenes, given, scene_ids=[scene_ids[i] for i in padded], prepared=some_prepared,
                                **settings)
    rows = B * scores.num_candidates
    return TrajectoryScores(arrays={name: value[:rows] for name, value in scores.arrays.items()},
                            scene_ids=list(scene_ids), future_time_s=scores.future_time_s,
                            scene_skip_reasons=scores.scene_skip_reasons[:B], num_candidates=scores.num_candidates)


def _score_apart(scenes, trajectories: GivenTrajectories, group, *, scene_ids, prepared, **settings) -> TrajectoryScores:
    """:func:`score_trajectories` on the scenes where ``group`` (B,) holds and on the rest, put back in order."""
    parts = []
    B = len(group)
    for mask in (group, ~group):
        index = np.flatnonzero(mask)
        # Each part padded to the batch's size with copies of its first scene: two kernel shapes per batch size
        # instead of one per split of it (every split recompiled the kernel, seconds each); a scene's scores do
        # not depend on the rest of its batch, and the copies' are dropped below.
        padded = np.concatenate([index, np.full(B - len(index), index[0])])
        some_scenes, given, some_prepared = _rows_of(scenes, trajectories, prepared, padded)
        part = score_trajectories(some_scenes, given, scene_ids=[scene_ids[i] for i in padded],
                                  prepared=some_prepared, **settings)
        parts.append((index, part))
    N = parts[0][1].num_candidates
    arrays = {}
    for name in parts[0][1].arrays:
        first = parts[0][1].arrays[name]
        merged = np.zeros((B, N) + first.shape[1:], first.dtype)
        for index, part in parts:
            merged[index] = part.arrays[name].reshape((B, N) + first.shape[1:])[:len(index)]
        arrays[name] = merged.reshape((B * N,) + first.shape[1:])
    arrays["scene_index"] = np.repeat(np.arange(B), N)
    reasons: list = [None] * B
    for index, part in parts:
        for k, i in enumerate(index):
            reasons[i] = part.scene_skip_reasons[k]
    return TrajectoryScores(arrays=arrays, scene_ids=list(scene_ids), future_time_s=parts[0][1].future_time_s,
                            scene_skip_reasons=reasons, num_candidates=N)


def _trim_edges(prepared: PreparedScenes) -> PreparedScenes:
    """Drop the boundary-edge padding no scene of the batch uses (to a power of two, so that batches share
    compilations): the exact drivable distance costs edges x points."""
    from drivemrp.sim.synthesis.prepare import FAR_EDGE_M

    # Read on the host as a whole (on CPU a view): slicing the device array first costs a dispatch per call.
    used = int((np.asarray(prepared.drivable_edges)[..., 0] < FAR_EDGE_M / 2).sum(-1).max(initial=0))
    size = min(int(prepared.drivable_edges.shape[1]), max(16, 1 << max(used - 1, 0).bit_length()))
    return prepared.replace(drivable_edges=prepared.drivable_edges[:, :size])


def _collect(out: dict, prepared: PreparedScenes, scene_ids: list[str], future_t: np.ndarray) -> TrajectoryScores:
    B, N = out["label"].shape
    arrays = {name: value.reshape((B * N,) + value.shape[2:]) for name, value in out.items()}
    arrays["scene_index"] = np.repeat(np.arange(B), N)
    arrays["candidate_index"] = np.tile(np.arange(N), B)
    track_ids = np.asarray(prepared.agent_track_id)
    for key in ("collision.closest_agent", "collision.collision_agent"):
        agent = arrays[key]
        arrays[key.replace("_agent", "_track_id")] = np.where(
            agent >= 0, track_ids[arrays["scene_index"], np.maximum(agent, 0)], -1)
    skip = np.asarray(prepared.skip_reason)
    return TrajectoryScores(arrays=arrays, scene_ids=list(scene_ids), future_time_s=np.asarray(future_t),
                            scene_skip_reasons=[None if s == SkipReason.OK else SkipReason(int(s)).name.lower()
                                                for s in skip], num_candidates=N)


def label_name(label: int) -> str:
    return LABEL_NAMES[RiskLabel(int(label))]


def infeasible_name(reason: int) -> str:
    return Infeasible(int(reason)).name.lower()
