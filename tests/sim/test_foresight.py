"""Labels at constant velocity: the boxes equal a scene that really drives so, and a lead that brakes after t0
makes a collision no picture of t0 foresees."""

import numpy as np

import itertools

from drivemrp.risk_labels import LABEL_NAMES, RiskLabel, primary_from_flags
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat, stack_scenes
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories
from drivemrp.sim.scoring.foresight import (collisions_at_constant_velocity, constant_velocity_prepared,
                                           label_with_collision)
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.prepare import prepare_scenes
from tests.render.scene_builders import straight_road_scene

CONFIG = SimulatorConfig()
RULES = RulesConfig()


def _driven_at_constant_velocity(scene):
    """The same scene with every road user's future rewritten to its t0 velocity (what the function predicts)."""
    flat = {k: np.array(v, copy=True) for k, v in scene_to_flat(scene).items()}
    now = scene.current_index
    t = flat["time_s"][now + 1:] - flat["time_s"][now]
    for name, speed in (("x_m", "vx_mps"), ("y_m", "vy_mps")):
        start, velocity = flat[f"agents.{name}"][:, now, None], flat[f"agents.{speed}"][:, now, None]
        flat[f"agents.{name}"][:, now + 1:] = start + velocity * t
    for name in ("heading_rad", "vx_mps", "vy_mps", "valid"):
        flat[f"agents.{name}"][:, now + 1:] = flat[f"agents.{name}"][:, now, None]
    return scene_from_flat(flat)


def test_the_predicted_boxes_are_those_of_a_scene_driven_at_constant_velocity(procedural_scenes):
    scenes = [scene for scene, _ in procedural_scenes[:12]]
    batch = stack_scenes(scenes)
    predicted = constant_velocity_prepared(batch, prepare_scenes(batch, CONFIG, RULES), CONFIG)
    reference = prepare_scenes(stack_scenes([_driven_at_constant_velocity(s) for s in scenes]), CONFIG, RULES)
    assert np.asarray(reference.ok).sum() >= 8
    for name in ("agent_valid", "agent_box", "agent_speed", "agent_sd"):
        np.testing.assert_allclose(np.asarray(getattr(predicted, name), np.float64),
                                   np.asarray(getattr(reference, name), np.float64), atol=1e-3, err_msg=name)
    # the logged futures differ from the prediction (IDM traffic speeds up and slows down): the check can fail
    logged = prepare_scenes(batch, CONFIG, RULES)
    assert np.abs(np.asarray(logged.agent_box) - np.asarray(predicted.agent_box)).max() > 0.5


def _lead_scene(*, lead_speed_mps: float, brake_after_t0_mps2: float):
    """The straight road with its lane's centreline; the ego at 10 m/s; a car 25 m ahead in the ego's lane at
    ``lead_speed_mps`` up to t0, braking at ``brake_after_t0_mps2`` to a stop after it."""
    flat = {k: np.array(v, copy=True) for k, v in scene_to_flat(straight_road_scene(with_agent=True)).items()}
    now = int(np.flatnonzero(np.isclose(flat["time_s"], 0.0))[0])
    t = flat["time_s"]
    speed = np.where(t <= 0, lead_speed_mps,
                     np.maximum(lead_speed_mps - brake_after_t0_mps2 * np.maximum(t, 0), 0))
    x = 25.0 + np.concatenate([lead_speed_mps * t[:now + 1], np.cumsum(speed[now + 1:]) * 0.1])
    points = flat["road_map.lane_centerline_xy_m"].shape[1]
    flat["road_map.lane_centerline_xy_m"][0] = np.stack([np.linspace(-20, 100, points), np.zeros(points)], -1)
    flat["road_map.lane_centerline_valid"][0] = True
    flat["road_map.lane_width_m"][0] = 3.5
    flat["agents.valid"][0] = True
    flat["agents.x_m"][0], flat["agents.vx_mps"][0] = x, speed
    return scene_from_flat(flat)


def _ego_at_10_mps(scene):
    t = np.asarray(scene.time_s)[..., scene.current_index + 1:].reshape(-1)   # one scene, batched or not
    return t, (10.0 * t)[None, None], np.zeros((1, 1, len(t)))


def test_a_lead_that_brakes_after_t0_gives_a_collision_no_picture_of_t0_foresees():
    braking = stack_scenes([_lead_scene(lead_speed_mps=10.0, brake_after_t0_mps2=8.0)])
    t, x, y = _ego_at_10_mps(braking)
    truth = score_trajectories(braking, GivenTrajectories(time_s=t, x_m=x, y_m=y), rules=RULES, config=CONFIG)
    foreseen = collisions_at_constant_velocity(braking, prepare_scenes(braking, CONFIG, RULES), t, x, y, rules=RULES,
                                               config=CONFIG)
    assert truth.labels[0, 0] == RiskLabel.COLLISION and not foreseen[0, 0]
    # a lead already stopped at t0 is hit either way: foreseeable
    stopped = stack_scenes([_lead_scene(lead_speed_mps=0.0, brake_after_t0_mps2=0.0)])
    truth = score_trajectories(stopped, GivenTrajectories(time_s=t, x_m=x, y_m=y), rules=RULES, config=CONFIG)
    foreseen = collisions_at_constant_velocity(stopped, prepare_scenes(stopped, CONFIG, RULES), t, x, y, rules=RULES,
                                               config=CONFIG)
    assert truth.labels[0, 0] == RiskLabel.COLLISION and foreseen[0, 0]


def test_the_label_with_the_collision_verdict_replaced_follows_the_rules_priority():
    names = [LABEL_NAMES[RiskLabel(k)] for k in range(1, 5)]
    for fired in itertools.product([False, True], repeat=4):
        flags = np.array([not any(fired), *fired])
        for collides in (False, True):
            expected = dict(zip(names, fired), **{LABEL_NAMES[RiskLabel.COLLISION]: collides})
            assert LABEL_NAMES[RiskLabel(int(label_with_collision(flags, np.array(collides))))] == \
                primary_from_flags(expected), (fired, collides)
