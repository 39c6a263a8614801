"""One dataset under review: the index, the queue, the live state and the decisions, behind one lock.

The web app and the CLI both go through :class:`ReviewSession`; it never holds a sample's pictures in
memory (they are served from the dataset folder) and answers ``next`` from vectors over the samples.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.review.queue_order import build_queue_order
from drivemrp.review.review_config import ReviewConfig
from drivemrp.review.review_state import ReviewState, double_review_mask
from drivemrp.review.sample_index import (current_fingerprint, index_from_rows, read_metadata, scan_dataset,
                                          split_files_digest)
from drivemrp.review.store import ReviewStore, default_db_path
from drivemrp.safe_paths import is_safe_name

REVIEWER_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._@:+-]{0,63}")
DECISION_FILTERS = ("undecided", "accept", "reject", "relabel", "decided")


class ReviewRefused(DriveMRPError):
    """A request the review cannot take; ``status`` is the HTTP status the web app answers with."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def check_reviewer(name: object) -> str:
    if not isinstance(name, str) or not REVIEWER_PATTERN.fullmatch(name):
        raise ReviewRefused(f"reviewer {name!r}: expected 1-64 characters of A-Z a-z 0-9 . _ @ : + -, starting "
                            f"with a letter or digit")
    return name


class ReviewSession:
    def __init__(self, data_dir: str | Path, config: ReviewConfig | None = None, *, db_path: str | Path | None = None,
                 progress: bool = False, exclusive: bool = False):
        self.data_dir = Path(data_dir).resolve()
        if not self.data_dir.is_dir():
            raise DriveMRPError(f"{data_dir}: not a folder; expected a DriveMRP dataset folder")
        self.config = config or ReviewConfig()
        self.metadata = read_metadata(self.data_dir)
        self.store = ReviewStore(db_path or default_db_path(self.data_dir), exclusive=exclusive)
        self.lock = self.store.lock
        digest = split_files_digest(self.data_dir)
        rows = self.store.sample_rows() if self.store.meta("dataset_digest") == digest else []
        self.reindexed = not rows
        if not rows:
            rows = scan_dataset(self.data_dir, progress=progress)
            self.store.replace_samples(rows, digest)
        self.index = index_from_rows(rows, horizon_s=float(self.metadata.get("horizon_s", 3.0)),
                                     thresholds=self.metadata["thresholds"])
        self.queue = build_queue_order(self.index, self.config)
        self.rank = np.empty(len(self.index), dtype=np.int64)
        self.rank[self.queue.order] = np.arange(len(self.index))
        self.state = ReviewState(self.index.ids, self.index.fingerprint,
                                 needs_two=double_review_mask(self.index.ids, self.config.double_review_share,
                                                              self.config.seed))
        for event in self.store.events():
            self.state.apply(event)
        self._filter_cache: dict[tuple, np.ndarray] = {}

    def close(self) -> None:
        self.store.close()

    # lookup
    def position(self, sample_id: object) -> int:
        if not is_safe_name(sample_id):
            raise ReviewRefused(f"sample id {sample_id!r}: not a valid sample id", 400)
        position = self.state.position.get(sample_id)
        if position is None:
            raise ReviewRefused(f"sample '{sample_id}': not in this dataset", 404)
        return position

    def _filter_mask(self, label: str | None, source: str | None, split: str | None) -> np.ndarray:
        key = (label, source, split)
        if key not in self._filter_cache:
            mask = np.ones(len(self.index), dtype=bool)
            for name, value, column in (("label", label, self.index.label), ("source", source, self.index.source),
                                        ("split", split, self.index.split)):
                if value:
                    if value not in set(column):
                        raise ReviewRefused(f"filter {name}={value!r}: no sample has it; present: "
                                            f"{', '.join(sorted(set(column)))}")
                    mask &= column == value
            self._filter_cache[key] = mask
        return self._filter_cache[key]

    # the queue
    def next_sample(self, reviewer: str, *, label: str | None = None, source: str | None = None,
                    split: str | None = None, decision: str = "undecided", after: str | None = None,
                    now_s: float | None = None) -> str | None:
        """The id of the next sample for ``reviewer`` under the filters, or None when nothing is left.

        ``decision=undecided`` (default): samples that still need a review and that this reviewer has not
        decided, doubt first; the answer is claimed for ``claim_s`` so another reviewer is given another one.
        Skipped samples come back once nothing else is left. ``decision=accept|reject|relabel|decided``:
        samples with such a live verdict, in queue order after the sample ``after``.
        """
        check_reviewer(reviewer)
        if decision not in DECISION_FILTERS:
            raise ReviewRefused(f"decision filter {decision!r}: expected one of {', '.join(DECISION_FILTERS)}")
        now_s = time.monotonic() if now_s is None else now_s
        with self.lock:
            mask = self._filter_mask(label, source, split)
            state = self.state
            if decision == "undecided":
                me = state.reviewer(reviewer)
                open_ = (state.review_count < state.required) & ~me.mine & mask
                free = (state.claimed_until <= now_s) | (state.claimed_by == reviewer)
                for candidates in (open_ & free & ~me.skipped, open_ & free, open_):
                    chosen = self._first_in_queue(candidates)
                    if chosen is not None:
                        state.claimed_by[chosen] = reviewer
                        state.claimed_until[chosen] = now_s + self.config.claim_s
                        return self.index.ids[chosen]
                return None
            decided = (state.review_count > 0) if decision == "decided" else (state.kind_count[decision] > 0)
            start = self.rank[self.position(after)] + 1 if after else 0
            return self._first_in_queue(decided & mask, start=start, as_id=True)

    def _first_in_queue(self, mask: np.ndarray, start: int = 0, as_id: bool = False):
        in_order = mask[self.queue.order[start:]]
        if not in_order.any():
            return None
        position = int(self.queue.order[start + int(np.argmax(in_order))])
        return self.index.ids[position] if as_id else position

    def progress(self) -> dict:
        with self.lock:
            reviewed = self.state.review_count > 0
            labels = self.index.label
            return {"total": len(self.index), "reviewed": int(reviewed.sum()),
                    "complete": int((self.state.review_count >= self.state.required).sum()),
                    "in_doubt": self.queue.num_doubt,
                    "per_label": {name: {"total": int((labels == name).sum()),
                                         "reviewed": int((reviewed & (labels == name)).sum())}
                                  for name in LABELS_IN_ORDER}}

    # decisions
    def decide(self, sample_id: str, *, reviewer: str, decision: str, label: str | None = None,
               reason: str | None = None, note: str | None = None, caption: str | None = None,
               fingerprint: str | None = None, origin: str = "web", time_utc: str | None = None):
        """Record one decision; returns the event. ``fingerprint``: the version of the sample the reviewer saw
        (from ``GET /api/samples/{id}``); a decision on a sample that changed since is refused (409)."""
        check_reviewer(reviewer)
        position = self.position(sample_id)
        if decision not in ("accept", "reject", "relabel", "skip"):
            raise ReviewRefused(f"decision {decision!r}: expected accept, reject, relabel or skip "
                                f"(undo has its own request)")
        machine = self.index.label[position]
        if decision == "relabel":
            if label not in LABELS_IN_ORDER:
                raise ReviewRefused(f"relabel of '{sample_id}': field 'label' is {label!r}, expected one of "
                                    f"{', '.join(LABELS_IN_ORDER)}")
        elif label is not None and decision != "accept":
            raise ReviewRefused(f"{decision} of '{sample_id}': field 'label' is only for relabel")
        if decision == "accept" and label not in (None, machine):
            raise ReviewRefused(f"accept of '{sample_id}' with label {label!r}: its label is {machine!r}; send "
                                f"decision 'relabel' to change it")
        if decision == "reject" and not (reason or "").strip():
            raise ReviewRefused(f"reject of '{sample_id}': field 'reason' is required (one of the listed reasons "
                                f"or free text)")
        for name, text, limit in (("reason", reason, 500), ("note", note, 2000), ("caption", caption, 20000)):
            if text is not None and (not isinstance(text, str) or len(text) > limit):
                raise ReviewRefused(f"{decision} of '{sample_id}': field '{name}' must be text of at most {limit} "
                                    f"characters")
        indexed = self.index.fingerprint[position]
        if fingerprint is not None and fingerprint != indexed:
            raise ReviewRefused(f"sample '{sample_id}' changed since it was loaded (version {fingerprint}, now "
                                f"{indexed}): reload it and decide again", 409)
        on_disk = current_fingerprint(self.data_dir, str(self.index.split[position]), sample_id)
        if on_disk != indexed:
            raise ReviewRefused(f"sample '{sample_id}' changed on disk since the review index was built (the "
                                f"dataset was rebuilt?): restart 'drivemrp review serve' to re-index; decision "
                                f"not recorded", 409)
        with self.lock:
            previous = self.state.top(position, reviewer)
            event = self.store.append(
                sample_id=sample_id, fingerprint=indexed, reviewer=reviewer, decision=decision,
                label=label if decision == "relabel" else None, reason=reason, note=note, caption=caption,
                previous={"machine_label": machine, "reviewer_verdict": previous.as_json() if previous else None},
                origin=origin, time_utc=time_utc)
            self.state.apply(event)
            if decision != "skip":
                self.state.claimed_until[position] = 0.0
        return event

    def undo(self, reviewer: str):
        """Undo the reviewer's latest verdict (the sample goes back to the queue); returns the undo event."""
        check_reviewer(reviewer)
        with self.lock:
            last = self.state.last_verdict(reviewer)
            if last is None:
                raise ReviewRefused(f"reviewer '{reviewer}' has no decision to undo", 409)
            event = self.store.append(sample_id=last.sample_id, fingerprint=last.fingerprint, reviewer=reviewer,
                                      decision="undo", undoes=last.event_id, previous=last.as_json())
            self.state.apply(event)
        return event
