"""The shortcut probes on hand-made samples: what they must find, and what they must not."""

from pathlib import Path

import numpy as np

from drivemrp.eval.audit.motion_probe import run_motion_probe
from drivemrp.eval.audit.samples import AuditSample
from drivemrp.risk_labels import LABELS_IN_ORDER

SCENE = ("no_risk", "collision", "illegal_lane_change")


def _sample(k: int, label: str, split: str, lateral_m: float, rng) -> AuditSample:
    t = np.linspace(0.1, 3.0, 30)
    # The sign of the lateral offset is random: the probe reads its size, left or right alike.
    y = np.sign(rng.uniform(-1, 1)) * lateral_m * np.sin(np.pi * t / 6.0)
    x = rng.uniform(5, 10) * t
    # Everything a real sample carries besides its motion says the label (the flags, the label with road users
    # at constant velocity, the partner of a collision): a probe that read any of it would beat chance.
    flags = {name: name == label for name in LABELS_IN_ORDER}
    partner = {"type": "vehicle", "speed_mps": 5.0, "x_m": 10.0, "y_m": 0.0} if label == "collision" else None
    return AuditSample(sample_id=f"s{k}", split=split, folder=Path("."), label=label, flags=flags,
                       features={"distance_travelled_m": float(x[-1])}, waypoints_m=np.stack([x, y], -1),
                       speed_mps=np.gradient(x, t), has_front_view=False, label_at_constant_velocity=label,
                       collision_partner=partner)


def _samples(lateral_for_label, n=600, seed=0):
    rng = np.random.default_rng(seed)
    labels = [SCENE[k % 3] for k in range(n)]
    return [_sample(k, label, "train" if k < 0.7 * n else "test", lateral_for_label(label, rng), rng)
            for k, label in enumerate(labels)]


def test_the_lateral_probe_reads_the_lateral_extent():
    # Each label has its own band of lateral extent, everything else is drawn alike.
    bands = {"no_risk": (0.0, 0.5), "collision": (1.0, 1.5), "illegal_lane_change": (2.0, 3.0)}
    result = run_motion_probe(_samples(lambda label, rng: rng.uniform(*bands[label])))
    assert result["lateral_only"]["accuracy"] > 0.95
    assert result["lateral_only"]["labels"] == list(SCENE)
    assert np.asarray(result["lateral_only"]["confusion"]).sum() == result["lateral_only"]["samples_test"] == 180


def test_no_probe_beats_chance_where_motion_carries_no_label():
    """The probes read the ego's motion and nothing else: where it carries no label, every probe is at chance,
    however plainly the rest of each sample gives its label away."""
    result = run_motion_probe(_samples(lambda label, rng: rng.uniform(0.0, 3.0)))
    for key in ("all", "scene_labels", "lateral_only"):
        # 180 test samples of three balanced labels: chance is 1/3, and 0.45 is 2.9 standard errors above it.
        assert result[key]["accuracy"] < 0.45, key


def test_the_motion_features_are_the_waypoints_speeds_and_their_steps():
    from drivemrp.eval.audit.motion_probe import motion_features

    sample = AuditSample(sample_id="s", split="train", folder=Path("."), label="no_risk", flags={}, features={},
                         waypoints_m=np.array([[1.0, -2.0], [3.0, -1.0], [6.0, 1.5]]),
                         speed_mps=np.array([4.0, 5.0, 7.0]), has_front_view=False)
    # x, y, v, then x and y steps from the origin (the ego at t0) and speed steps from the first speed.
    expected = [1, 3, 6, -2, -1, 1.5, 4, 5, 7, 1, 2, 3, -2, 1, 2.5, 0, 1, 2]
    np.testing.assert_allclose(motion_features(sample), expected)


def test_val_and_test_are_scored_and_train_is_fitted():
    rng = np.random.default_rng(1)
    samples = [_sample(k, SCENE[k % 3], ("train", "val", "test")[k % 5 % 3], rng.uniform(0, 3), rng)
               for k in range(150)]
    result = run_motion_probe(samples)["scene_labels"]
    assert result["samples_train"] == sum(s.split == "train" for s in samples)
    assert result["samples_test"] == sum(s.split in ("val", "test") for s in samples)


def test_a_probe_needs_two_labels_to_fit_and_something_to_score():
    rng = np.random.default_rng(2)
    two = [_sample(k, SCENE[k % 2], "train" if k < 60 else "test", rng.uniform(0, 3), rng) for k in range(90)]
    fitted = run_motion_probe(two)["scene_labels"]
    assert fitted["accuracy"] is not None and fitted["samples_test"] == 30
    # A label the test split lacks has recall 0, not 1.
    assert fitted["recall"]["illegal_lane_change"] == 0.0
    one = [_sample(k, "collision", "train" if k < 60 else "test", rng.uniform(0, 3), rng) for k in range(90)]
    assert run_motion_probe(one)["scene_labels"]["accuracy"] is None
    only_train = [s for s in two if s.split == "train"]
    assert run_motion_probe(only_train)["scene_labels"] == {"accuracy": None, "samples_train": 60, "samples_test": 0}
