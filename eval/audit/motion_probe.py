"""The shortcut probe: how much of the label the ego's own motion gives away, with no scene at all.

A gradient-boosting classifier (scikit-learn's ``HistGradientBoostingClassifier``) on the trajectory alone:
the waypoints, the speeds and their first and second differences over the horizon. Trained on the train
split, scored on val + test (the splits go by log, so no scene is on both sides). Reported twice: over all
five labels, and as a three-class probe over the labels that need the scene (no risk, collision, illegal
lane change; chance about 1/3), which a dataset free of the shortcut keeps near chance. The acceleration
labels should stay decidable from motion: they are motion.

A third probe sees one number only, the path's largest lateral offset, on the scene labels: the part of the
motion cue the rules themselves force. An illegal lane change must move sideways far enough for a corner to
cross a line, while ``dataset.max_sideways_collision_share`` keeps most collisions in lane, so lateral extent
alone beats chance on any dataset that meets that cap; the gap between this probe and the full one is what the
paths' shapes give away beyond it.
"""

from __future__ import annotations

import numpy as np

from drivemrp.eval.audit.samples import AuditSample

SCENE_LABELS = ("no_risk", "collision", "illegal_lane_change")


def motion_features(sample: AuditSample) -> np.ndarray:
    """(6F,) waypoints, speed and their differences (F = horizon poses)."""
    x, y = sample.waypoints_m[:, 0], sample.waypoints_m[:, 1]
    v = sample.speed_mps
    return np.concatenate([x, y, v, np.diff(x, prepend=0.0), np.diff(y, prepend=0.0), np.diff(v, prepend=v[0])])


def lateral_extent_feature(sample: AuditSample) -> np.ndarray:
    """(1,) the largest absolute lateral offset of the path in the ego frame at t0, m."""
    return np.array([np.abs(sample.waypoints_m[:, 1]).max()])


def _fit_score(train: list[AuditSample], test: list[AuditSample], labels: tuple[str, ...], seed: int,
               features=motion_features) -> dict:
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.metrics import accuracy_score, confusion_matrix, recall_score

    train = [s for s in train if s.label in labels]
    test = [s for s in test if s.label in labels]
    if len({s.label for s in train}) < 2 or not test:
        return {"accuracy": None, "samples_train": len(train), "samples_test": len(test)}
    model = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.1, random_state=seed)
    model.fit(np.stack([features(s) for s in train]), [s.label for s in train])
    predicted = model.predict(np.stack([features(s) for s in test]))
    truth = [s.label for s in test]
    recall = recall_score(truth, predicted, labels=list(labels), average=None, zero_division=0)
    return {"accuracy": float(accuracy_score(truth, predicted)), "samples_train": len(train),
            "samples_test": len(test), "recall": dict(zip(labels, map(float, recall))),
            "confusion": confusion_matrix(truth, predicted, labels=list(labels)).tolist(), "labels": list(labels)}


def run_motion_probe(samples: list[AuditSample], *, seed: int = 0) -> dict:
    """``{"all": {...}, "scene_labels": {...}, "lateral_only": {...}}`` each with accuracy, per-label recall and
    the confusion (``lateral_only``: the scene labels from the largest lateral offset alone)."""
    from drivemrp.risk_labels import LABELS_IN_ORDER

    train = [s for s in samples if s.split == "train"]
    test = [s for s in samples if s.split != "train"]
    return {"all": _fit_score(train, test, LABELS_IN_ORDER, seed),
            "scene_labels": _fit_score(train, test, SCENE_LABELS, seed),
            "lateral_only": _fit_score(train, test, SCENE_LABELS, seed, features=lateral_extent_feature)}
