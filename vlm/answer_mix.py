"""Risk-only answers for a share of the training samples (``risk_only_answer_share`` in the train config).

Why: under teacher forcing the caption's risk sentence is predictable from the
trajectory analysis written before it ("minimum distance 0.0 m", "brakes at up
to 6.98 m/s²"), so the label tokens send the vision tower next to no signal;
only the analysis's numbers have to be read off the pictures. A sample whose
answer is cut to its ``#Trajectory risk:`` section (same prompt, same pictures)
has nothing before the label but the pictures: its label has to be read from
them. Which samples: a fixed share chosen by a hash of the sample id and the
seed, so a rerun, a resumed run and every process of a distributed run pick the
same ones. Only the training split is mixed; evaluation and prediction always
see the dataset's own answers.
"""

from __future__ import annotations

import hashlib

from drivemrp.vlm.label_completion import RISK_HEADER


def caption_risk_section(caption: str) -> str | None:
    """``caption`` from its last ``#Trajectory risk:`` header on (the header kept), or None without one. Our own
    captions only (the exact header); a model's answers are read by :mod:`drivemrp.label_parser`."""
    at = caption.rfind(RISK_HEADER)
    return None if at < 0 else caption[at:]


def takes_risk_only_answer(sample_id: str, share: float, seed: int) -> bool:
    """Whether ``sample_id`` is among the ``share`` (0..1) of samples trained on its risk section alone."""
    if share <= 0.0:
        return False
    digest = hashlib.blake2b(f"{seed}:{sample_id}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") / 2.0 ** 64 < share


def training_answer(sample_id: str, caption: str, share: float, seed: int) -> str:
    """The answer a training sample is given: its risk section for the chosen share, else the whole caption
    (also for a caption without a risk header, which has nothing to cut to)."""
    if takes_risk_only_answer(sample_id, share, seed):
        section = caption_risk_section(caption)
        if section is not None:
            return section
    return caption
