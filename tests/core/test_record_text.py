"""trajectory.json's text: the same record back, one top-level key per line, no NaN."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.dataset_format import record_json_text

values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
                      | st.text(), lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=5), inner, max_size=4), max_leaves=12)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.text(max_size=8), values, max_size=6))
def test_the_text_reads_back_as_the_record(record):
    assert json.loads(record_json_text(record)) == record


def test_one_sorted_key_per_line():
    text = record_json_text({"label": "collision", "trajectory": {"x_m": [0.5, 1.25], "t_s": [0.1, 0.2]}, "id": "a\nb"})
    lines = text.splitlines()
    assert lines[0] == "{" and lines[-1] == "}"
    assert [json.loads("{" + line.rstrip(",") + "}") for line in lines[1:-1]] == [
        {"id": "a\nb"}, {"label": "collision"}, {"trajectory": {"t_s": [0.1, 0.2], "x_m": [0.5, 1.25]}}]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_number_is_refused(bad):
    """NaN and inf are not JSON: a reader in another language would fail on the file."""
    with pytest.raises(ValueError):
        record_json_text({"features": {"peak": bad}})
