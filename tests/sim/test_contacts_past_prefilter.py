"""Contacts the top-k pre-filter cannot see: found by an exhaustive host check, and such samples never kept."""

import numpy as np
import shapely

from drivemrp.config import load_config
from drivemrp.sim.rules.collision import any_contact_exhaustive
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import index_scene, stack_scenes
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.synthesis.kernel import synthesize
from tests.shapely_footprints import footprints
from tests.sim.test_synthesis import CONFIG, _recheck


def test_the_exhaustive_check_agrees_with_shapely():
    rng = np.random.default_rng(4)
    rows, agents, steps, margin = 40, 6, 5, 0.3
    ego = np.concatenate([rng.uniform(-8, 8, (rows, steps, 2)), rng.uniform(-np.pi, np.pi, (rows, steps, 1)),
                          np.broadcast_to([4.8, 1.9], (rows, steps, 2))], -1)
    agent = np.concatenate([rng.uniform(-8, 8, (rows, agents, steps, 2)),
                            rng.uniform(-np.pi, np.pi, (rows, agents, steps, 1)),
                            rng.uniform(0.5, 6.0, (rows, agents, steps, 2))], -1)
    valid = rng.random((rows, agents, steps)) < 0.4
    got = any_contact_exhaustive(ego, agent, valid, margin_m=margin)
    expected = np.zeros(rows, bool)
    for r in range(rows):
        for f in range(steps):
            ego_shape = footprints(ego[r, f, 0:1], ego[r, f, 1:2], ego[r, f, 2:3], ego[r, f, 3:4], ego[r, f, 4:5])[0]
            live = np.flatnonzero(valid[r, :, f])
            others = footprints(agent[r, live, f, 0], agent[r, live, f, 1], agent[r, live, f, 2], agent[r, live, f, 3],
                                agent[r, live, f, 4])
            expected[r] |= bool((shapely.distance(ego_shape, others) < margin).any())
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(got, expected)


def test_queues_keep_no_sample_with_a_contact_past_the_prefilter():
    """Egos creeping in queues: more than top_k road users within the bound, and a contact with one ranked past
    them (scenes 57, 78 and 149 of stream 7 had kept samples that shapely finds in contact and the kernel did not).
    Those are dropped and counted; every kept sample's contact verdict agrees with shapely."""
    rules = RulesConfig()
    config = load_config(ProceduralSceneConfig, None, ["ego.creeping_probability=0.2"])
    items = [generate_scene(config, 7, index) for index in (57, 78, 149)]
    scenes = stack_scenes([scene for scene, _ in items])
    batch = synthesize(scenes, CONFIG, rules, seed=3, scene_ids=[meta.scene_id for _, meta in items])
    dropped = sum(v for k, v in batch.stats["dropped"].items() if k.endswith("contact past the pre-filter"))
    assert dropped >= 3
    for index in range(len(batch)):
        scene = index_scene(scenes, int(batch.arrays["scene_index"][index]))
        check = _recheck(scene, batch, index, rules)
        assert check["any_contact"] == bool(batch.arrays["collision.any_contact"][index]), index
