"""Sample selection, rule by rule, on small hand-made candidate tables: quotas and their rounding, the units'
shares, the split of a log, the lateral balance's arithmetic, and each budget of ``select_scene_samples``."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from drivemrp.render.sample_selection import (DRAWN, MULTI_FLAG, SIDEWAYS_COLLISIONS, TRANSPLANTED, LateralBalance,
                                              label_quotas, multi_flag_budgets, select_scene_samples,
                                              sideways_collision_budget, split_for_log, transplant_budgets,
                                              unit_quotas)
from drivemrp.risk_labels import LABEL_NAMES, LABELS_IN_ORDER, RiskLabel

NO_RISK, COLLISION, LANE_CHANGE = (LABEL_NAMES[label] for label in
                                   (RiskLabel.NO_RISK, RiskLabel.COLLISION, RiskLabel.ILLEGAL_LANE_CHANGE))


def test_the_left_over_sample_goes_to_the_largest_remainder_not_the_largest_label():
    # 10 x (0.52, 0.48) = 5.2 and 4.8: floors 5 + 4, the one left to the 0.8 remainder.
    assert label_quotas(10, {NO_RISK: 0.52, COLLISION: 0.48}) == {**{n: 0 for n in LABELS_IN_ORDER},
                                                                  NO_RISK: 5, COLLISION: 5}


def test_the_remainders_go_round_the_units_from_the_first():
    quotas = {name: 1 for name in LABELS_IN_ORDER}       # each label one sample over 3 units
    per_unit = [unit_quotas(quotas, unit, 3) for unit in range(3)]
    for k, name in enumerate(LABELS_IN_ORDER):
        assert [q[name] for q in per_unit] == [1 if unit == k % 3 else 0 for unit in range(3)]


def _position(log: str, seed: int) -> float:
    digest = hashlib.sha256(f"{seed}:{log}".encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") / 2**64


def test_a_log_exactly_on_a_split_edge_goes_to_the_split_above():
    position = _position("log-a", 7)
    assert split_for_log("log-a", 7, (position, 0.0, 1.0 - position)) == "test"
    assert split_for_log("log-a", 7, (position + 1e-12, 0.0, 1.0)) == "train"


def test_ratios_that_leave_a_gap_at_the_top_give_the_last_split():
    assert {split_for_log(f"log-{k}", 0, (0.0, 0.0, 0.0)) for k in range(20)} == {"test"}


def test_budgets_of_labels_missing_from_the_quota_are_zero():
    assert transplant_budgets({}, [RiskLabel.COLLISION], 1.0) == {TRANSPLANTED + COLLISION: 0, DRAWN + COLLISION: 0}
    assert transplant_budgets({COLLISION: 7}, [RiskLabel.COLLISION], 0.5) == {TRANSPLANTED + COLLISION: 3,
                                                                             DRAWN + COLLISION: 4}
    assert set(multi_flag_budgets({}, 0.0).values()) == {0}
    assert set(multi_flag_budgets({}, 0.5).values()) == {0}
    assert sorted(multi_flag_budgets({}, 0.5)) == sorted(MULTI_FLAG + n for n in LABELS_IN_ORDER if n != NO_RISK)
    assert sideways_collision_budget({}, 1.0) == 0 and sideways_collision_budget({}, 0.5) == 0
    assert sideways_collision_budget({COLLISION: 9}, 0.5) == 4


def test_the_lateral_balance_is_add_one_smoothed_shares_against_the_labels_mean():
    balance = LateralBalance([0, 1], edges_m=(1.0, 2.0))      # three bins: < 1 m, 1-2 m, >= 2 m
    balance.add(0, np.array([0.5, -0.5, 1.5]))                # label 0 holds 2, 1, 0; label 1 nothing
    # label 0: (3, 2, 1) / 6; label 1: (1, 1, 1) / 3; their mean (5/12, 1/3, 1/4).
    np.testing.assert_allclose(balance.surplus(0, np.array([0.2, 1.2, 2.5])), [1 / 12, 0.0, -1 / 12])
    np.testing.assert_allclose(balance.surplus(1, np.array([0.2, 2.5])), [-1 / 12, 1 / 12])
    assert balance.counts.shape == (2, 3)
    assert balance.bins(np.array([0.99, 1.0, 2.0, -3.0])).tolist() == [0, 1, 2, 2]


def _table(labels, *, flags=None, offsets=None, donor=None, steps=4):
    """Candidates of one scene: ``labels`` (n,), flags (n, 5) (the label's own flag unless given), lateral offsets."""
    labels = np.asarray(labels)
    n = len(labels)
    if flags is None:
        flags = np.zeros((n, 5), bool)
        flags[labels > 0, labels[labels > 0]] = True
    offsets = np.zeros(n) if offsets is None else np.asarray(offsets, float)
    arrays = {"label": labels, "flags": np.asarray(flags), "candidate_index": np.arange(n),
              "feature.max_lateral_offset_m": offsets,
              "trajectory.x_m": np.tile(np.arange(steps, dtype=float), (n, 1)),
              "trajectory.y_m": np.tile(offsets[:, None], (1, steps))}
    return arrays, (None if donor is None else np.asarray(donor))


def _select(arrays, remaining, cap=10, donor=None, **kwargs):
    rows, rejected = select_scene_samples(arrays, np.arange(len(arrays["label"])), remaining, cap, donor, **kwargs)
    return rows, rejected


def test_a_spent_quota_takes_nothing_even_when_overdrawn():
    arrays, _ = _table([0, 0, 0])
    remaining = {NO_RISK: -1}
    assert _select(arrays, remaining)[0] == [] and remaining == {NO_RISK: -1}


def test_a_non_finite_trajectory_is_rejected_and_other_float_columns_are_not_checked():
    arrays, _ = _table([0, 0, 0])
    arrays["trajectory.x_m"][1, 2] = np.nan
    arrays["feature.max_lateral_offset_m"] = np.array([0.0, 0.0, np.nan])
    arrays["feature.other"] = np.array([np.inf, 0.0, 0.0])
    rows, rejected = _select(arrays, {NO_RISK: 3})
    assert rows == [0, 2] and rejected == {"non-finite trajectory": 1}


def test_a_twin_of_a_no_risk_path_is_still_a_twin():
    # donor label 0 (the path was no-risk where it was drawn) marks a twin as much as any other label.
    arrays, donor = _table([1, 1], donor=[0, -1])
    remaining = {COLLISION: 2, TRANSPLANTED + COLLISION: 0, DRAWN + COLLISION: 2}
    assert _select(arrays, remaining, donor=donor)[0] == [1]
    assert remaining == {COLLISION: 1, TRANSPLANTED + COLLISION: 0, DRAWN + COLLISION: 1}


def test_twins_come_before_drawn_paths_while_their_budget_lasts():
    arrays, donor = _table([1, 1, 1], donor=[-1, -1, 3])
    remaining = {COLLISION: 1, TRANSPLANTED + COLLISION: 1, DRAWN + COLLISION: 5}
    assert _select(arrays, remaining, donor=donor)[0] == [2]
    assert remaining == {COLLISION: 0, TRANSPLANTED + COLLISION: 0, DRAWN + COLLISION: 5}
    remaining = {COLLISION: 3, TRANSPLANTED + COLLISION: 1, DRAWN + COLLISION: 5}
    assert _select(arrays, remaining, donor=donor)[0] == [0, 1, 2]
    assert remaining == {COLLISION: 0, TRANSPLANTED + COLLISION: 0, DRAWN + COLLISION: 3}


def test_several_flag_samples_fill_their_whole_budget():
    flags = np.zeros((3, 5), bool)
    flags[:, RiskLabel.COLLISION] = True
    flags[:2, RiskLabel.ABNORMAL_ACCELERATION] = True           # rows 0 and 1 also speed up
    arrays, _ = _table([1, 1, 1], flags=flags)
    remaining = {COLLISION: 3, MULTI_FLAG + COLLISION: 2}
    assert _select(arrays, remaining)[0] == [0, 1, 2]
    assert remaining == {COLLISION: 0, MULTI_FLAG + COLLISION: 0}
    remaining = {COLLISION: 3, MULTI_FLAG + COLLISION: 1}
    assert _select(arrays, remaining)[0] == [0, 2]              # the single-flag row first, then one of the others


def test_the_sideways_budget_binds_collisions_only_and_one_metre_is_not_sideways():
    arrays, _ = _table([1, 1, 0, 4], offsets=[1.0, 1.01, 3.0, 3.0])
    remaining = {COLLISION: 2, NO_RISK: 1, LANE_CHANGE: 1, SIDEWAYS_COLLISIONS: 0}
    assert _select(arrays, remaining)[0] == [0, 2, 3]
    assert remaining == {COLLISION: 1, NO_RISK: 0, LANE_CHANGE: 0, SIDEWAYS_COLLISIONS: 0}
