"""Who decided what: the live review state, replayed from the event log and kept current per event.

Per (sample, reviewer) a stack of verdicts (accept / reject / relabel); the top is that reviewer's
current decision. An undo pops the reviewer's latest verdict; a skip sends a sample to the end of
that reviewer's queue. Events made on another version of a sample (its fingerprint differs from the
index) are stale: kept in the log, counted, never live.

Arrays are in sample positions ``(num_samples,)`` so the queue's ``next`` is a few vector operations.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from drivemrp.review.store import VERDICTS, Event

REJECTED = "rejected"   # the outcome of a reject, beside the five labels (agreement, export)


def double_review_mask(ids: list[str], share: float, seed: int) -> np.ndarray:
    """Samples a second reviewer also sees: a hash of (seed, id) below ``share`` (stable across restarts)."""
    if share <= 0:
        return np.zeros(len(ids), dtype=bool)
    hashes = np.array([zlib.crc32(f"{seed}:{sample_id}".encode()) for sample_id in ids], dtype=np.float64)
    return hashes / 2.0 ** 32 < share


def outcome(event: Event, machine_label: str) -> str:
    """What a verdict says the sample is: a label name, or ``rejected``."""
    if event.decision == "reject":
        return REJECTED
    if event.decision == "relabel":
        return event.label
    return machine_label


@dataclasses.dataclass
class ReviewerState:
    mine: np.ndarray                                   # bool: this reviewer has a live verdict
    skipped: np.ndarray                                # bool: skipped (comes back after the rest)
    verdict_stack: list[int] = dataclasses.field(default_factory=list)   # live verdict event ids, in order


class ReviewState:
    def __init__(self, ids: list[str], fingerprints: list[str], *, needs_two: np.ndarray):
        self.ids = ids
        self.position = {sample_id: position for position, sample_id in enumerate(ids)}
        self.fingerprints = fingerprints
        self.required = np.where(needs_two, 2, 1).astype(np.int64)
        self.review_count = np.zeros(len(ids), dtype=np.int64)
        self.kind_count = {kind: np.zeros(len(ids), dtype=np.int64) for kind in VERDICTS}
        self.reviewers: dict[str, ReviewerState] = {}
        self.stacks: dict[tuple[int, str], list[Event]] = {}
        self.events_by_id: dict[int, Event] = {}
        self.stale_events = 0
        self.claimed_by = np.full(len(ids), "", dtype=object)
        self.claimed_until = np.zeros(len(ids), dtype=np.float64)

    def reviewer(self, name: str) -> ReviewerState:
        if name not in self.reviewers:
            self.reviewers[name] = ReviewerState(np.zeros(len(self.ids), dtype=bool),
                                                 np.zeros(len(self.ids), dtype=bool))
        return self.reviewers[name]

    def top(self, position: int, reviewer: str) -> Event | None:
        stack = self.stacks.get((position, reviewer))
        return stack[-1] if stack else None

    def live_verdicts(self, position: int) -> dict[str, Event]:
        """Each reviewer's current verdict on one sample."""
        return {name: self.top(position, name) for name in self.reviewers if self.top(position, name)}

    def _set_top(self, position: int, reviewer: str, before: Event | None, after: Event | None) -> None:
        if before is not None:
            self.kind_count[before.decision][position] -= 1
        if after is not None:
            self.kind_count[after.decision][position] += 1
        if (before is None) != (after is None):
            self.review_count[position] += 1 if after is not None else -1
            self.reviewer(reviewer).mine[position] = after is not None

    def apply(self, event: Event) -> None:
        """Bring the state up to date with one event (in log order)."""
        self.events_by_id[event.event_id] = event
        position = self.position.get(event.sample_id)
        if position is None or event.fingerprint != self.fingerprints[position]:
            self.stale_events += 1
            return
        state = self.reviewer(event.reviewer)
        if event.decision == "skip":
            state.skipped[position] = True
        elif event.decision in VERDICTS:
            stack = self.stacks.setdefault((position, event.reviewer), [])
            before = stack[-1] if stack else None
            stack.append(event)
            self._set_top(position, event.reviewer, before, event)
            state.verdict_stack.append(event.event_id)
            state.skipped[position] = False
        elif event.decision == "undo" and event.undoes is not None:
            undone = self.events_by_id.get(event.undoes)
            if undone is None or undone.event_id not in state.verdict_stack:
                return
            state.verdict_stack.remove(undone.event_id)
            stack = self.stacks.get((position, event.reviewer), [])
            before = stack[-1] if stack else None
            if undone in stack:
                stack.remove(undone)
            self._set_top(position, event.reviewer, before, stack[-1] if stack else None)

    def last_verdict(self, reviewer: str) -> Event | None:
        stack = self.reviewer(reviewer).verdict_stack
        return self.events_by_id[stack[-1]] if stack else None
