"""The rewards GRPO trains against, each computed from the sample's record (the rules are the verifier).

Every reward takes TRL's reward-function arguments (``completions`` and the dataset's columns, one entry per
sampled answer) and returns one float in [0, 1] per answer:

- ``label``: 1 when the risk the answer names (``drivemrp.label_parser``) is the rules' label;
- ``fact_precision``: the answer's claims that the record bears out, of all it makes (0 for an answer that makes
  none: saying nothing is not being right);
- ``fact_recall``: the reference's facts the answer states correctly;
- ``format``: half for the three section headers in order, half for writing no sentence twice.

TRL weights them (``GRPOConfig.reward_weights``, from the config's ``grpo`` section) and logs each one's mean, so
the run's log holds the learning curve of every reward.
"""

from __future__ import annotations

import json
from functools import lru_cache

from drivemrp.caption_format import section_starts
from drivemrp.fact_score import reference_facts, score_answer
from drivemrp.label_parser import parse_risk_label
from drivemrp.sentences import cut_at_repeated_sentence

REWARD_NAMES = ("label", "fact_precision", "fact_recall", "format")


def completion_text(completion) -> str:
    """The text of one sampled answer: a string, or a conversation ``[{"role": "assistant", "content": ...}]``
    whose content is a string or a list of ``{"type": "text", "text": ...}`` parts."""
    if isinstance(completion, str):
        return completion
    parts = []
    for message in completion:
        content = message.get("content", "")
        if isinstance(content, str):
            parts.append(content)
        else:
            parts += [part.get("text", "") for part in content if isinstance(part, dict)]
    return "".join(parts)


@lru_cache(maxsize=4096)
def _record(record_json: str) -> dict:
    return json.loads(record_json)


def label_reward(completions, label, **_) -> list[float]:
    return [float(parse_risk_label(completion_text(c)) == true) for c, true in zip(completions, label)]


@lru_cache(maxsize=4096)
def _reference_keys(reference: str, record_json: str) -> frozenset[str]:
    """A prompt's reference facts, read once for all its sampled answers and both fact rewards."""
    return frozenset(reference_facts(reference, _record(record_json)))


@lru_cache(maxsize=4096)
def _answer_facts(text: str, reference: str, record_json: str) -> tuple[float, float]:
    """``(precision, recall)`` of one sampled answer: read once for both fact rewards (TRL calls each reward
    function on the same answers). No claims: precision 0; a reference with no facts: recall 1."""
    score = score_answer(text, None, _record(record_json), reference_keys=set(_reference_keys(reference, record_json)))
    return score.precision or 0.0, score.recall if score.recall is not None else 1.0


def _fact_scores(completions, reference, record) -> list[tuple[float, float]]:
    return [_answer_facts(completion_text(c), ref, rec) for c, ref, rec in zip(completions, reference, record)]


def fact_precision_reward(completions, reference, record, **_) -> list[float]:
    return [precision for precision, _ in _fact_scores(completions, reference, record)]


def fact_recall_reward(completions, reference, record, **_) -> list[float]:
    return [recall for _, recall in _fact_scores(completions, reference, record)]


def format_score(text: str) -> float:
    in_order = section_starts(text) is not None
    _, repeats = cut_at_repeated_sentence(text)
    return 0.5 * in_order + 0.5 * (not repeats)


def format_reward(completions, **_) -> list[float]:
    return [format_score(completion_text(c)) for c in completions]


REWARD_FUNCTIONS = {"label": label_reward, "fact_precision": fact_precision_reward,
                    "fact_recall": fact_recall_reward, "format": format_reward}


def reward_functions(weights: dict[str, float]) -> tuple[list, list[float]]:
    """The reward functions with a weight above 0, in :data:`REWARD_NAMES` order, and their weights (TRL names
    each reward by its function's ``__name__`` in the log: ``rewards/label_reward/mean`` ...)."""
    names = [name for name in REWARD_NAMES if weights.get(name, 0.0) > 0]
    return [REWARD_FUNCTIONS[name] for name in names], [float(weights[name]) for name in names]
