"""The ablation's reading of its own numbers: the paired difference between two rows scored on the same
samples (against scipy's paired t statistic) and the ordering sentence built from it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from drivemrp.eval.paper_tables import ordering_sentence, paired_difference


def test_the_paired_difference_is_scipys_paired_t_statistic_times_its_error():
    rng = np.random.default_rng(3)
    a, b = rng.random(400) < 0.45, rng.random(400) < 0.35
    diff, se = paired_difference(a, b)
    assert diff == pytest.approx(100 * (a.mean() - b.mean()))
    assert diff / se == pytest.approx(stats.ttest_rel(a.astype(float), b.astype(float)).statistic)


def test_shared_answers_tighten_the_error_against_independent_ones():
    rng = np.random.default_rng(4)
    a = rng.random(500) < 0.5
    b = a.copy()
    b[np.flatnonzero(a)[:15]] = False                  # B loses 15 samples A has: 3 points, always the same way
    diff, se = paired_difference(a, b)
    independent = 100 * np.sqrt(a.mean() * (1 - a.mean()) / 500 + b.mean() * (1 - b.mean()) / 500)
    assert diff == pytest.approx(3.0) and se < independent / 3
    assert "separated" in ordering_sentence({"A": list(a), "B": list(b)})


def test_the_ordering_ranks_by_accuracy_and_calls_close_rows_within_noise():
    rng = np.random.default_rng(5)
    good = rng.random(300) < 0.6
    close = good.copy()                                # 16 answers lost, 12 others won: 1.3 points apart
    close[np.flatnonzero(good)[:16]] = False
    close[np.flatnonzero(~good)[:12]] = True
    floor = np.zeros(300, bool)
    floor[:60] = True                                  # 20 %, like a majority answer
    text = ordering_sentence({"floor": list(floor), "close": list(close), "good": list(good)})
    first = text.splitlines()[0]
    assert first.startswith("Ordering by accuracy on the same 300 samples: ")
    names = [part.split(" (")[0] for part in first.split(": ", 1)[1].rstrip(".").split(" > ")]
    assert names == sorted(["floor", "close", "good"], key=lambda n: -{"floor": floor, "close": close,
                                                                        "good": good}[n].mean())
    lines = [line for line in text.splitlines() if line.startswith("- ")]
    assert len(lines) == 2 and "within noise" in lines[0] and lines[1].endswith("(separated)")
    assert "not how a new training run would fall" in text      # the error is the test samples', said so
    tied = ordering_sentence({"A": [True, False, False], "B": [False, True, False], "C": [False] * 3})
    assert tied.splitlines()[0].endswith(": A (33.3) = B (33.3) > C (0.0).")
