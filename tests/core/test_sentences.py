"""Sentences of an answer and the cut at its first repeated sentence: known texts and properties."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.sentences import cut_at_repeated_sentence, sentence_spans, sentences

WORDS = st.text(alphabet="abcdefg ", min_size=2, max_size=12).map(lambda s: " ".join(s.split())).filter(bool)


def test_known_answers():
    looping = ("#Scene description: A road.\n#Trajectory analysis: It runs into vehicle 2.\n"
               "#Trajectory risk: It reaches vehicle 2. The risk is collision. The risk is collision. Risk: collision. "
               "The risk is collision.")
    cut, was_cut = cut_at_repeated_sentence(looping)
    assert was_cut and cut.endswith("#Trajectory risk: It reaches vehicle 2. The risk is collision.")
    assert cut == looping[:looping.index(" The risk is collision. Risk")]
    trained = "#Scene description: A road.\n#Trajectory analysis: It brakes.\n#Trajectory risk: The risk is no risk."
    assert cut_at_repeated_sentence(trained) == (trained, False)
    assert cut_at_repeated_sentence("It brakes.   It  brakes. More.") == ("It brakes.", True)   # spacing hides nothing
    assert cut_at_repeated_sentence("") == ("", False)
    assert sentences("A b.\n\nC d?  E") == ["A b.", "C d?", "E"]
    assert sentence_spans("  A.  B.") == [(2, 4), (6, 8)]


@settings(max_examples=80, deadline=None)
@given(parts=st.lists(WORDS, min_size=0, max_size=8), joiner=st.sampled_from([" ", "\n", "  "]))
def test_the_cut_is_the_longest_prefix_without_a_repeated_sentence(parts, joiner):
    text = joiner.join(f"{p}." for p in parts)
    cut, was_cut = cut_at_repeated_sentence(text)
    assert text.startswith(cut)
    kept = sentences(cut)
    assert len(kept) == len(set(kept))                      # no sentence twice in what is kept
    written = sentences(text)
    assert was_cut == (len(written) != len(set(written)))   # cut exactly when the text repeats one
    if was_cut:
        assert written[len(kept)] in kept                   # it stops at the first repeat, not later
    else:
        assert cut == text
