"""Training answers with some of their sentences left out (``sentence_dropout`` in the train config).

Why: every template caption states every fact, so a model fine-tuned on them writes every sentence whatever it
can read off the pictures: the numbers it cannot read (the plan's speeds, the road users' ids and counts) come
from the text prior, and they are mostly false. Sampled at any temperature such a model never tries the answer
that leaves out what it cannot back, so reinforcement learning against the fact score (``train --method grpo``)
has nothing to prefer it to. A model that has seen answers with sentences missing learns that each sentence of
the scene description and the trajectory analysis is optional; sampling then tries answers with and without
each one, and the rewards can tell which of them the model gets right.

What is left out: each sentence of the ``#Scene description:`` and ``#Trajectory analysis:`` sections with
probability ``share``, independently, chosen by a hash of the seed, the sample id and the sentence's place, so a
rerun, a resumed run and every process of a distributed run drop the same ones. The section headers and the
whole ``#Trajectory risk:`` section (the verdict and its reason) always stay. A section whose sentences all went
keeps its header alone. Only the training split is changed; evaluation, prediction and GRPO's references see the
dataset's own answers.
"""

from __future__ import annotations

import hashlib

from drivemrp.caption_format import SECTIONS, section_starts
from drivemrp.sentences import sentence_spans


def _dropped(seed: int, sample_id: str, section: int, sentence: int, share: float) -> bool:
    digest = hashlib.blake2b(f"{seed}:{sample_id}:{section}:{sentence}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") / 2.0 ** 64 < share


def drop_sentences(caption: str, sample_id: str, share: float, seed: int) -> str:
    """``caption`` with each sentence of its first two sections left out with probability ``share`` (0..1);
    the headers and the risk section kept. A caption without the three headers in order comes back whole
    (there is no section to leave sentences out of)."""
    if share <= 0.0:
        return caption
    starts = section_starts(caption)
    if starts is None:
        return caption
    parts = []
    for index, header in enumerate(SECTIONS[:-1]):
        body_start, body_end = starts[index] + len(header), starts[index + 1]
        body = caption[body_start:body_end]
        kept = [body[start:end] for number, (start, end) in enumerate(sentence_spans(body))
                if not _dropped(seed, sample_id, index, number, share)]
        parts.append(header + ("" if not kept else " " + " ".join(kept)) + "\n")
    return "".join(parts) + caption[starts[-1]:]
