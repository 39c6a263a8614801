"""nuPlan's contact classes against a reference built from shapely and plain trigonometry, the reported
contact of a candidate against a loop over its slots, and the lane count of a footprint against the exact
geometry of a curved lane."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, box

from drivemrp.sim.rules.collision_class import (AT_FAULT_CLASSES, CollisionClass, classify_contacts,
                                                collision_verdict, corners_in_several_lanes,
                                                footprint_in_several_lanes, labelled_class_mask)
from drivemrp.sim.scene.model import AgentType

MARGIN_M = 0.3
REAR_TO_CENTER_M = 1.4


def _placed(geometry, x, y, heading):
    return affinity.translate(affinity.rotate(geometry, heading, origin=(0, 0), use_radians=True), x, y)


def _reference_class(ego, agent):
    """nuPlan's order (no_ego_at_fault_collisions.py), each test written from its definition."""
    if ego["speed_mps"] <= 0.05:
        return CollisionClass.STOPPED_EGO
    if agent["speed_mps"] <= 0.05 or agent["agent_type"] == AgentType.STATIC_OBJECT:
        return CollisionClass.STOPPED_TRACK
    bearing = math.atan2(agent["y"] - ego["rear_y"], agent["x"] - ego["rear_x"]) - ego["heading"]
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    if abs(bearing) > math.radians(150.0):
        return CollisionClass.ACTIVE_REAR
    hl, hw = ego["half_length"], ego["half_width"]
    front_edge = _placed(LineString([(hl, hw), (hl, -hw)]), ego["x"], ego["y"], ego["heading"])
    agent_box = _placed(box(-agent["half_length"], -agent["half_width"], agent["half_length"], agent["half_width"]),
                        agent["x"], agent["y"], agent["heading"])
    if front_edge.intersects(agent_box) or front_edge.distance(agent_box) < MARGIN_M:
        return CollisionClass.ACTIVE_FRONT
    return CollisionClass.ACTIVE_LATERAL_MULTI_LANE if ego["multi_lane"] else CollisionClass.ACTIVE_LATERAL_IN_LANE


def _random_contacts(rng, n):
    """Ego at the origin-ish, an agent in contact range all around it; speeds on and near the stop threshold."""
    heading = rng.uniform(-np.pi, np.pi, n)
    x, y = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
    ego = {"x": x, "y": y, "heading": heading, "rear_x": x - REAR_TO_CENTER_M * np.cos(heading),
           "rear_y": y - REAR_TO_CENTER_M * np.sin(heading), "half_length": np.full(n, 2.4),
           "half_width": np.full(n, 1.0), "speed_mps": rng.choice([0.0, 0.05, 0.051, 3.0, 8.0, 12.0], n),
           "multi_lane": rng.uniform(size=n) < 0.5}
    distance, bearing = rng.uniform(1.0, 5.5, n), rng.uniform(-np.pi, np.pi, n)
    agent = {"x": x + distance * np.cos(heading + bearing), "y": y + distance * np.sin(heading + bearing),
             "heading": rng.uniform(-np.pi, np.pi, n), "half_length": rng.uniform(0.3, 2.5, n),
             "half_width": rng.uniform(0.3, 1.2, n), "speed_mps": rng.choice([0.0, 0.05, 0.051, 2.0, 9.0], n),
             "agent_type": rng.choice([int(t) for t in AgentType], n)}
    return ego, agent


def _kernel_inputs(ego, agent):
    as32 = lambda v: jnp.asarray(np.asarray(v, np.float32))  # noqa: E731
    kernel_ego = {k: as32(ego[k]) for k in ("rear_x", "rear_y", "x", "y", "half_length", "half_width", "speed_mps")}
    kernel_ego.update(cos=as32(np.cos(ego["heading"])), sin=as32(np.sin(ego["heading"])),
                      multi_lane=jnp.asarray(ego["multi_lane"]))
    kernel_agent = {k: as32(agent[k]) for k in ("x", "y", "half_length", "half_width", "speed_mps")}
    kernel_agent.update(cos=as32(np.cos(agent["heading"])), sin=as32(np.sin(agent["heading"])),
                        agent_type=jnp.asarray(agent["agent_type"], jnp.int32))
    return kernel_ego, kernel_agent


def test_contact_classes_agree_with_the_reference():
    rng = np.random.default_rng(3)
    ego, agent = _random_contacts(rng, 1500)
    got = np.asarray(classify_contacts(*_kernel_inputs(ego, agent), margin_m=MARGIN_M))
    want = np.array([int(_reference_class({k: v[i] for k, v in ego.items()}, {k: v[i] for k, v in agent.items()}))
                     for i in range(len(got))])
    # Every class occurs, so each branch is compared; float32 vs float64 may disagree on a hair-thin edge.
    assert set(want.tolist()) == set(range(1, len(CollisionClass)))
    assert (got != want).sum() <= 3, np.flatnonzero(got != want)[:10]
    assert got.dtype == np.int32


@pytest.mark.parametrize("speed, stopped", [(0.0, True), (0.05, True), (0.051, False)])
def test_stopped_means_at_most_five_centimetres_per_second(speed, stopped):
    ego, agent = _random_contacts(np.random.default_rng(0), 1)
    ego["speed_mps"][:] = speed
    agent["speed_mps"][:] = 5.0
    agent["agent_type"][:] = int(AgentType.VEHICLE)
    got = int(classify_contacts(*_kernel_inputs(ego, agent), margin_m=MARGIN_M)[0])
    assert (got == CollisionClass.STOPPED_EGO) == stopped
    ego["speed_mps"][:], agent["speed_mps"][:] = 5.0, speed
    got = int(classify_contacts(*_kernel_inputs(ego, agent), margin_m=MARGIN_M)[0])
    assert (got == CollisionClass.STOPPED_TRACK) == stopped


@pytest.mark.parametrize("bearing_deg, behind", [(149.0, False), (150.5, True), (151.0, True), (-151.0, True),
                                                 (-149.0, False), (180.0, True)])
def test_behind_means_more_than_150_degrees_off_the_heading_from_the_rear_axle(bearing_deg, behind):
    heading = 0.7
    rear = np.array([10.0, -3.0])
    to_agent = 6.0 * np.array([math.cos(heading + math.radians(bearing_deg)),
                               math.sin(heading + math.radians(bearing_deg))])
    ego = {"x": [rear[0] + REAR_TO_CENTER_M * math.cos(heading)], "y": [rear[1] + REAR_TO_CENTER_M * math.sin(heading)],
           "heading": np.array([heading]), "rear_x": [rear[0]], "rear_y": [rear[1]], "half_length": [2.4],
           "half_width": [1.0], "speed_mps": [5.0], "multi_lane": np.array([False])}
    agent = {"x": [rear[0] + to_agent[0]], "y": [rear[1] + to_agent[1]], "heading": np.array([0.0]),
             "half_length": [2.0], "half_width": [0.9], "speed_mps": [5.0],
             "agent_type": np.array([int(AgentType.VEHICLE)])}
    got = int(classify_contacts(*_kernel_inputs(ego, agent), margin_m=MARGIN_M)[0])
    assert (got == CollisionClass.ACTIVE_REAR) == behind
    if not behind:   # 6 m to the side or behind-ish: not at the front edge either
        assert got == CollisionClass.ACTIVE_LATERAL_IN_LANE


def test_front_edge_contact_needs_the_margin():
    """An agent straight ahead, its rear 0.29 / 0.31 m from the front bumper."""
    for gap, front in ((0.29, True), (0.31, False)):
        ego = {"x": [0.0], "y": [0.0], "heading": np.array([0.0]), "rear_x": [-REAR_TO_CENTER_M], "rear_y": [0.0],
               "half_length": [2.4], "half_width": [1.0], "speed_mps": [5.0], "multi_lane": np.array([True])}
        agent = {"x": [2.4 + gap + 2.0], "y": [0.0], "heading": np.array([0.0]), "half_length": [2.0],
                 "half_width": [0.9], "speed_mps": [5.0], "agent_type": np.array([int(AgentType.VEHICLE)])}
        got = int(classify_contacts(*_kernel_inputs(ego, agent), margin_m=MARGIN_M)[0])
        assert got == (CollisionClass.ACTIVE_FRONT if front else CollisionClass.ACTIVE_LATERAL_MULTI_LANE)


def test_labelled_classes_mask():
    mask = np.asarray(labelled_class_mask(AT_FAULT_CLASSES))
    assert [c.name.lower() for c in CollisionClass if mask[c]] == ["stopped_track", "active_front",
                                                                  "active_lateral_multi_lane"]
    assert not np.asarray(labelled_class_mask(())).any()
    with pytest.raises(ValueError, match="unknown \\['active_sideways'\\]"):
        labelled_class_mask(("active_front", "active_sideways"))
    with pytest.raises(ValueError, match="unknown \\['none'\\]"):   # "no contact" is not a class to label
        labelled_class_mask(("none",))


def _verdict_reference(steps, classes, labelled):
    """Per candidate: the earliest labelled contact, else the earliest; ties to the lower slot."""
    out = []
    for step_row, class_row in zip(steps, classes):
        hits = [(s, slot) for slot, s in enumerate(step_row) if s >= 0]
        chosen = [(s, slot) for s, slot in hits if labelled[class_row[slot]]] or hits
        out.append(min(chosen) if chosen else None)
    return out


def test_the_reported_contact_is_the_first_labelled_one_else_the_first():
    """Hand-placed contacts: agents parked (stopped track, labelled) or driving behind the ego (active rear,
    not labelled), first touched at chosen steps in chosen slots."""
    n, k, frames, agents = 6, 3, 8, 4
    ego = {"x": jnp.zeros((n, frames)), "y": jnp.zeros((n, frames)), "rear_x": jnp.full((n, frames), -1.4),
           "rear_y": jnp.zeros((n, frames)), "cos": jnp.ones((n, frames)), "sin": jnp.zeros((n, frames)),
           "speed_mps": jnp.full((n, frames), 6.0), "half_length": 2.4, "half_width": 1.0}
    agent_box = np.zeros((agents, frames, 5), np.float32)
    agent_box[..., 3:] = (4.0, 1.8)
    agent_box[[0, 1], :, 0] = 8.0                      # ahead (agents 0, 1: stopped -> stopped_track)
    agent_box[[2, 3], :, 0] = -9.0                     # behind (agents 2, 3: moving -> active_rear)
    speed = np.zeros((agents, frames), np.float32)
    speed[[2, 3]] = 7.0
    slot_agent = np.array([[0, 2, 3], [2, 3, 1], [2, 3, 0], [1, 0, 2], [0, 1, 2], [1, 2, 3]], np.int32)
    slot_step = np.array([[5, 2, -1], [1, 4, 6], [3, 3, -1], [4, 4, 2], [-1, -1, -1], [0, -1, -1]], np.int32)
    out = collision_verdict(jnp.asarray(slot_agent), jnp.asarray(slot_step), ego,
                            jnp.asarray(agent_box), jnp.asarray(speed),
                            jnp.asarray([int(AgentType.VEHICLE)] * agents, jnp.int32), margin_m=MARGIN_M,
                            labelled=labelled_class_mask(AT_FAULT_CLASSES),
                            several_lanes_at=lambda steps: steps >= 4)
    cls = np.where(np.isin(slot_agent, [0, 1]), CollisionClass.STOPPED_TRACK, CollisionClass.ACTIVE_REAR)
    labelled = np.asarray(labelled_class_mask(AT_FAULT_CLASSES))
    for row, chosen in enumerate(_verdict_reference(slot_step, cls, labelled)):
        if chosen is None:
            assert int(out.collision_class[row]) == CollisionClass.NONE
            assert int(out.first_collision_step[row]) == -1 and int(out.collision_agent[row]) == -1
            assert not bool(out.any_contact[row]) and not bool(out.collision[row])
            assert not bool(out.ego_multi_lane[row])
            continue
        step, slot = chosen
        assert int(out.first_collision_step[row]) == step
        assert int(out.collision_agent[row]) == slot_agent[row, slot]
        assert int(out.collision_class[row]) == cls[row, slot]
        assert bool(out.collision[row]) == bool(labelled[cls[row, slot]])
        assert bool(out.any_contact[row])
        assert bool(out.ego_multi_lane[row]) == (step >= 4)
    # Row 0: the labelled contact at step 5 wins over the earlier unlabelled one at step 2.
    assert int(out.first_collision_step[0]) == 5 and int(out.collision_agent[0]) == 0
    # Row 2: a tie at step 3 between two unlabelled contacts goes to the lower slot.
    assert int(out.collision_agent[2]) == 2
    # Row 5: a contact at the very first step counts.
    assert bool(out.collision[5]) and int(out.first_collision_step[5]) == 0
    for key in ("collision_class", "first_collision_step", "collision_agent"):
        assert np.asarray(getattr(out, key)).dtype == np.int32, key


def test_verdict_classes_agree_with_the_reference_on_random_boxes():
    """The verdict's own reading of agent boxes (heading, half sizes, speeds) into the classifier, one contact
    per candidate at step 0, against the shapely reference."""
    rng = np.random.default_rng(8)
    n = 800
    ego, agent = _random_contacts(rng, n)
    as32 = lambda v: jnp.asarray(np.asarray(v, np.float32)[:, None])  # noqa: E731  (N, F=1)
    kernel_ego = {k: as32(ego[k]) for k in ("rear_x", "rear_y", "x", "y", "speed_mps")}
    kernel_ego.update(cos=as32(np.cos(ego["heading"])), sin=as32(np.sin(ego["heading"])), half_length=2.4,
                      half_width=1.0)
    boxes = np.stack([agent["x"], agent["y"], agent["heading"], 2 * agent["half_length"], 2 * agent["half_width"]],
                     -1)[:, None].astype(np.float32)                                           # (A=N, F=1, 5)
    out = collision_verdict(jnp.arange(n, dtype=jnp.int32)[:, None], jnp.zeros((n, 1), jnp.int32), kernel_ego, jnp.asarray(boxes), jnp.asarray(agent["speed_mps"][:, None],
                                                                                  jnp.float32),
                            jnp.asarray(agent["agent_type"], jnp.int32), margin_m=MARGIN_M,
                            labelled=labelled_class_mask(AT_FAULT_CLASSES),
                            several_lanes_at=lambda steps: jnp.asarray(ego["multi_lane"])[:, None])
    want = np.array([int(_reference_class({k: v[i] for k, v in ego.items()}, {k: v[i] for k, v in agent.items()}))
                     for i in range(n)])
    got = np.asarray(out.collision_class)
    assert set(want.tolist()) == set(range(1, len(CollisionClass)))
    assert (got != want).sum() <= 2, np.flatnonzero(got != want)[:10]
    labelled = np.isin(want, [int(CollisionClass[name.upper()]) for name in AT_FAULT_CLASSES])
    assert (np.asarray(out.collision) == labelled).mean() > 0.998


@pytest.mark.parametrize("offsets, several", [
    ([0.0, 1.7, -1.7, 0.5], False), ([0.0, 1.8, 0.2, 0.1], True), ([-1.8, -0.2, -0.3, -1.0], True),
    ([3.6, 4.0, 5.2, 2.0], False),          # all in the lane to the left
    ([1.74, 1.0, 0.0, -1.74], False), ([1.76, 1.0, 0.0, -1.74], True), ([-1.76, 0.0, 0.0, 0.0], True),
])
def test_corner_lanes(offsets, several):
    assert bool(corners_in_several_lanes(jnp.asarray([offsets]), 3.5)[0]) == several
    # Any leading shape: (2, 3, 4) at once equals each footprint alone.
    cube = jnp.asarray(np.broadcast_to(np.asarray(offsets, np.float32), (2, 3, 4)).copy())
    assert np.asarray(corners_in_several_lanes(cube, 3.5)).tolist() == [[several] * 3] * 2


def test_footprint_lanes_agree_with_the_exact_geometry_of_a_curved_lane():
    """A reference circle of radius 1/kappa: each corner's exact lateral offset is its distance from the
    circle's centre, less the radius; the kernel's second-order reading must name the same lanes."""
    rng = np.random.default_rng(5)
    n = 2000
    d = rng.uniform(-1.6, 1.6, n)
    relative = rng.uniform(-0.15, 0.15, n)
    kappa = rng.choice([0.0, 0.01, -0.02, 0.03], n)
    length, width, lane = 4.9, 2.0, 3.5
    got = np.asarray(footprint_in_several_lanes(jnp.asarray(d), jnp.asarray(relative), jnp.asarray(kappa),
                                                rear_to_center_m=REAR_TO_CENTER_M, length_m=length, width_m=width,
                                                lane_width_m=lane))
    agree = checked = 0
    for i in range(n):
        # Rear axle at arc length 0 on the reference, offset d to the left; the reference heads +x at s = 0.
        axle = np.array([0.0, d[i]])
        footprint = _placed(box(REAR_TO_CENTER_M - length / 2, -width / 2, REAR_TO_CENTER_M + length / 2, width / 2),
                            axle[0], axle[1], relative[i])
        corners = np.asarray(footprint.exterior.coords)[:4]
        if kappa[i] == 0.0:
            lateral = corners[:, 1]
        else:
            centre = np.array([0.0, 1.0 / kappa[i]])
            lateral = (1.0 / kappa[i] - np.hypot(*(corners - centre).T) * np.sign(kappa[i]))
        lanes = np.floor(lateral / lane + 0.5)
        margin_to_boundary = np.abs((lateral / lane + 0.5) - np.round(lateral / lane + 0.5)) * lane
        if margin_to_boundary.min() < 0.05:
            continue   # a corner within 5 cm of a boundary: the second-order reading may fall either side
        checked += 1
        agree += bool(got[i]) == bool(lanes.max() != lanes.min())
    assert checked > 0.8 * n
    assert agree == checked
    assert 0.2 < got.mean() < 0.8


def test_footprint_lanes_are_exact_on_a_straight_lane_at_any_heading():
    """On a straight reference (no curvature term) the corner offsets are a rigid rotation: exact at headings up
    to 0.6 rad, checked to a millimetre of the lane boundaries."""
    rng = np.random.default_rng(6)
    n = 1500
    d, relative = rng.uniform(-2.0, 2.0, n), rng.uniform(-0.6, 0.6, n)
    length, width, lane = 4.9, 2.0, 3.5
    got = np.asarray(footprint_in_several_lanes(jnp.asarray(d), jnp.asarray(relative), jnp.zeros(n),
                                                rear_to_center_m=REAR_TO_CENTER_M, length_m=length, width_m=width,
                                                lane_width_m=lane))
    checked = 0
    for i in range(n):
        footprint = _placed(box(REAR_TO_CENTER_M - length / 2, -width / 2, REAR_TO_CENTER_M + length / 2, width / 2),
                            0.0, d[i], relative[i])
        lateral = np.asarray(footprint.exterior.coords)[:4, 1]
        position = lateral / lane + 0.5
        if (np.abs(position - np.round(position)) * lane).min() < 1e-3:
            continue
        checked += 1
        lanes = np.floor(position)
        assert bool(got[i]) == bool(lanes.max() != lanes.min()), (d[i], relative[i])
    assert checked > 0.99 * n
