"""What a picture of t0 can tell: each path's label with every road user moved on at its t0 velocity.

The pictures show road users' past and their velocity at t0, never their future (nobody has it when a plan
is judged). The most a picture-reader can foresee is therefore the risk that follows if every road user keeps
its t0 velocity: the constant-velocity prediction, the usual baseline of motion forecasting. A sample whose
rule-made label differs under that prediction owes its label to what a road user does after t0 (a lead that
brakes, a car that changes lanes into the ego's path): no picture of t0 holds it, and a model that misses it
has not failed to read the picture. Collision is the only rule that reads road users:
``collisions_at_constant_velocity`` scores given paths against the prediction, ``label_with_collision`` puts
that verdict into a sample's flags; synth records the result per sample (``label_at_constant_velocity``, with
``dataset.foreseeability``) and ``dataset audit`` reports how many labels agree.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import Scene
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.frenet import project_to_path
from drivemrp.sim.synthesis.prepare import PreparedScenes


def constant_velocity_prepared(scenes: Scene, prepared: PreparedScenes, config: SimulatorConfig) -> PreparedScenes:
    """``prepared`` (of ``scenes``, batch ``(B,)``) with each road user's future replaced by its t0 box moved on at
    its t0 velocity: ``x(t) = x0 + vx0 t``, ``y(t) = y0 + vy0 t``, the t0 heading kept, valid over the whole
    horizon exactly where it is valid at t0 (one that appears after t0 stays unseen). The map fields are shared."""
    agents, current = scenes.agents, scenes.current_index
    time_s = np.asarray(scenes.time_s, np.float64)                                   # (B, T)
    t = time_s[:, current + 1:] - time_s[:, current:current + 1]                      # (B, F) s after t0
    x0, y0 = (np.asarray(field, np.float64)[:, :, current] for field in (agents.x_m, agents.y_m))   # (B, A)
    vx0, vy0 = (np.nan_to_num(np.asarray(field, np.float64)[:, :, current]) for field in (agents.vx_mps, agents.vy_mps))
    heading0 = np.asarray(agents.heading_rad, np.float64)[:, :, current]
    valid0 = np.asarray(agents.valid)[:, :, current] & np.asarray(prepared.ok)[:, None]  # (B, A)
    x = x0[..., None] + vx0[..., None] * t[:, None, :]                                # (B, A, F)
    y = y0[..., None] + vy0[..., None] * t[:, None, :]
    length = np.broadcast_to(np.asarray(agents.length_m, np.float64)[..., None], x.shape)
    width = np.broadcast_to(np.asarray(agents.width_m, np.float64)[..., None], x.shape)
    box = np.stack([x, y, np.broadcast_to(heading0[..., None], x.shape), length, width], -1)
    valid = np.broadcast_to(valid0[..., None], x.shape)
    box = np.where(valid[..., None], np.nan_to_num(box), 0.0).astype(np.float32)
    speed = np.where(valid, np.hypot(vx0, vy0)[..., None], 0.0).astype(np.float32)
    sd = np.zeros(x.shape + (2,), np.float32)
    ref_xy, ref_heading = np.asarray(prepared.ref_xy, np.float64), np.asarray(prepared.ref_heading, np.float64)
    for b in np.flatnonzero(np.asarray(prepared.ok)):
        # the same projection prepare_scenes gives the logged boxes (their centres onto the reference line)
        s, d = project_to_path(ref_xy[b], ref_heading[b], config.reference.step_m,
                               np.nan_to_num(np.stack([x[b], y[b]], -1)))
        sd[b] = np.stack([s, d], -1)
    return dataclasses.replace(prepared, agent_box=box, agent_valid=np.ascontiguousarray(valid), agent_speed=speed,
                               agent_sd=sd)


def collisions_at_constant_velocity(scenes: Scene, prepared: PreparedScenes, time_s: np.ndarray, x_m: np.ndarray,
                                    y_m: np.ndarray, *, rules: RulesConfig, config: SimulatorConfig,
                                    scene_ids: list[str] | None = None) -> np.ndarray:
    """Whether rear-axle paths ``x_m``, ``y_m`` ``(B, N, T)`` at ``time_s`` (T,) collide ``(B, N)`` on ``scenes``
    with every road user at constant velocity (scored exactly as given, as
    :func:`drivemrp.sim.scoring.api.score_trajectories` scores any path)."""
    from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories

    scores = score_trajectories(scenes, GivenTrajectories(time_s=time_s, x_m=x_m, y_m=y_m), rules=rules,
                                config=config, scene_ids=scene_ids,
                                prepared=constant_velocity_prepared(scenes, prepared, config))
    return scores.arrays["collision.collision"].reshape(scores.labels.shape)


def label_with_collision(flags: np.ndarray, collision: np.ndarray) -> np.ndarray:
    """The primary RiskLabel ``(...)`` of rule flags ``(..., 5)`` (indexed by RiskLabel) with the collision flag
    replaced by ``collision`` ``(...)``: collision is the only rule that reads other road users, so this is a
    path's label at constant velocity, every other verdict exactly the one it has (no rescoring of its
    kinematics, which could tip a threshold). Labelled by the rules' own :func:`primary_label`."""
    from drivemrp.sim.rules.labels import primary_label

    flags = np.array(flags, bool, copy=True)
    flags[..., RiskLabel.COLLISION] = collision
    return np.asarray(primary_label(flags), np.int32)
