"""The pixel probe's training: its budget-aware learning rate, and that it learns what a picture plainly shows."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.budget_schedule import budget_lr_factor
from drivemrp.eval.audit.pixel_probe import run_pixel_probe


@given(st.floats(0.1, 1e4), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_the_rate_falls_linearly_to_zero_over_the_budget(budget_s, a, b):
    early, late = sorted((a, b))
    assert budget_lr_factor(0.0, budget_s) == 1.0
    assert budget_lr_factor(budget_s * late, budget_s) <= budget_lr_factor(budget_s * early, budget_s)
    assert budget_lr_factor(budget_s * late, budget_s) == pytest.approx(1.0 - late)
    assert budget_lr_factor(2.0 * budget_s, budget_s) == 0.0


# A step budget, never a wall-clock one: the same training on a busy machine as on an idle one.
STEPS = 60


def _quadrant_pictures(n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Label k = a bright square at the k-th of five places on a noisy grey picture."""
    y = rng.integers(0, len(LABELS_IN_ORDER), n)
    x = rng.integers(90, 140, (n, 3, 32, 32)).astype(np.uint8)
    for i, k in enumerate(y):
        r, c = divmod(int(k), 3)
        x[i, :, 4 + 14 * r:12 + 14 * r, 2 + 10 * c:10 + 10 * c] = 250
    return x, y


def test_the_probe_learns_a_plainly_visible_label_in_a_few_hundred_steps():
    rng = np.random.default_rng(0)
    train_x, train_y = _quadrant_pictures(400, rng)
    test_x, test_y = _quadrant_pictures(200, rng)
    result = run_pixel_probe(train_x, train_y, test_x, test_y, steps=STEPS, seed=0)
    assert result["accuracy"] >= 0.9, result
    assert result["steps"] == STEPS
    assert np.asarray(result["confusion"]).sum() == 200
    # the per-sample predictions are those the figures were computed from
    predicted = np.asarray(result["predicted"])
    assert predicted.shape == (200,)
    assert result["accuracy"] == np.mean(predicted == test_y)
    assert np.asarray(result["confusion"])[test_y[0], predicted[0]] >= 1
