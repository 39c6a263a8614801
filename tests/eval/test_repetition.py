"""The degenerate-answer count: known texts, a property over built ones, and the report's figure per method."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.eval.repetition import is_degenerate, most_repeated_sentence_count, sentences

WORDS = st.text(alphabet="abcdefghij ", min_size=3, max_size=20).map(lambda s: " ".join(s.split())).filter(bool)


def test_known_answers():
    looping = "#Scene description: The ego's 1. The ego's 1. The ego's 1. The ego's 1.\n#Trajectory risk: no risk."
    assert most_repeated_sentence_count(looping) == 3 and is_degenerate(looping)   # the first one carries its header
    trained = ("#Scene description: A straight road. The ego drives at 9.1 m/s.\n#Trajectory analysis: It stays "
               "in its lane. It stays clear of every road user.\n#Trajectory risk: The risk is no risk.")
    assert most_repeated_sentence_count(trained) == 1 and not is_degenerate(trained)
    assert not is_degenerate("It brakes. It brakes.")          # twice is wording, three times a loop
    assert is_degenerate("It brakes.  It brakes.\nIt  brakes.")  # whitespace does not hide a repeat
    assert sentences("") == [] and most_repeated_sentence_count("   ") == 0


@settings(max_examples=60, deadline=None)
@given(sentence=WORDS, others=st.lists(WORDS, max_size=4, unique=True), times=st.integers(1, 6))
def test_a_sentence_written_k_times_is_counted_k_times(sentence, others, times):
    others = [o for o in others if o != sentence]
    text = " ".join([f"{sentence}."] * times + [f"{o}." for o in others])
    assert most_repeated_sentence_count(text) >= times
    assert is_degenerate(text) == (most_repeated_sentence_count(text) >= 3)
    if times >= 3:
        assert is_degenerate(text)
