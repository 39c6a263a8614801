"""Which synthesized samples go into the dataset: label quotas, per-scene caps, the split of each scene.

Quotas: the dataset's ``num_samples`` split over labels by the normalised
``label_mix`` (largest remainder, so they sum exactly), then over work units
(the labels' remainders dealt round the units in turn, so unit totals differ by at most one).
Within a scene at most ``max_samples_per_scene_per_label`` samples of a label
are taken, in candidate order (candidates are already random draws), which
spreads every label over many scenes; before candidate order come single-flag samples, transplanted twins
while their budget lasts, and an order against the ego-motion shortcut (``LateralBalance``). Budgets within a
label's quota hold back samples with several flags (``multi_flag_budgets``) and sideways collisions.

Splits go by log (``SceneMeta.log_name``): a hash of (seed, log) picks the
split, so every scene of a log lands in the same split on every machine.
"""

from __future__ import annotations

import hashlib
from collections import Counter

import numpy as np

from drivemrp.risk_labels import LABEL_NAMES, LABELS_IN_ORDER, RiskLabel
from drivemrp.dataset_format import SPLITS


def label_quotas(num_samples: int, shares: dict[str, float]) -> dict[str, int]:
    """Samples per label summing to ``num_samples`` (largest-remainder rounding, ties in label order)."""
    exact = {name: num_samples * shares.get(name, 0.0) for name in LABELS_IN_ORDER}
    quotas = {name: int(np.floor(value)) for name, value in exact.items()}
    left = num_samples - sum(quotas.values())
    order = sorted(LABELS_IN_ORDER, key=lambda n: (-(exact[n] - quotas[n]), LABELS_IN_ORDER.index(n)))
    for name in order[:left]:
        quotas[name] += 1
    return quotas


def unit_quotas(quotas: dict[str, int], unit: int, num_units: int) -> dict[str, int]:
    """The share of each label's quota that unit ``unit`` of ``num_units`` must fill."""
    out, offset = {}, 0
    for name in LABELS_IN_ORDER:
        base, extra = divmod(quotas[name], num_units)
        # The remainders go round the units one after another, so unit totals differ by at most one.
        out[name] = base + (1 if (unit - offset) % num_units < extra else 0)
        offset += extra
    return out


def split_for_log(log_name: str, seed: int, ratios: tuple[float, float, float]) -> str:
    """The split of every scene of ``log_name``: a seeded hash mapped onto the cumulative ratios."""
    digest = hashlib.sha256(f"{seed}:{log_name}".encode("utf-8")).digest()
    position = int.from_bytes(digest[:8], "big") / 2**64
    cumulative = np.cumsum(ratios)
    for split, edge in zip(SPLITS, cumulative):
        if position < edge:
            return split
    return SPLITS[-1]


def sample_id(scene_id: str, label: str, candidate_index: int) -> str:
    """Deterministic and unique within a dataset: the scene, the label, the candidate."""
    return f"{scene_id}--{label}--c{candidate_index:04d}"


SIDEWAYS_M = 1.0                      # a sample "moves sideways" when its largest lateral offset exceeds this
SIDEWAYS_COLLISIONS = "collision_sideways"   # the key of the sideways-collision budget in ``remaining``


TRANSPLANTED = "transplanted:"   # + a label name: how many of that label's samples may be transplanted twins
DRAWN = "drawn:"                 # + a label name: how many of that label's samples may be paths drawn on their scene


def transplant_budgets(quota: dict[str, int], labels, share: float) -> dict[str, int]:
    """A unit's budgets for each of ``labels``: ``share`` of its quota transplanted twins, the rest paths drawn
    on their own scene (the share is met, not left to which scenes came first: a unit draws scenes until both
    are spent, or ``transplants.patience_scenes``).

    The twins are not dealt over the labels their paths come from: tried (a no-risk twin half collision paths,
    half lane changes'), it left the ego-motion probe where it was (0.541 vs 0.547 on 6,000 samples) and took
    six times the scenes, as lane changes that collide elsewhere are rare."""
    budgets = {}
    for label in labels:
        name = LABEL_NAMES[label]
        twins = int(np.floor(quota.get(name, 0) * share + 1e-9))
        budgets[TRANSPLANTED + name], budgets[DRAWN + name] = twins, quota.get(name, 0) - twins
    return budgets


MULTI_FLAG = "multi_flag:"      # + a label name: how many of that label's samples may also carry another flag


def multi_flag_budgets(quota: dict[str, int], min_single_flag_share: float) -> dict[str, int]:
    """A unit's budgets of samples whose primary label is not their only flag: ``1 - min_single_flag_share`` of
    each risky label's quota (no-risk samples carry no flag). A collision that also crosses a solid line is read
    as the crossing (the pixel probe named 0.29 of those, 0.59 of single-flag collisions), so each label keeps at
    least that share of samples that teach it alone."""
    return {MULTI_FLAG + name: int(np.floor(quota.get(name, 0) * (1.0 - min_single_flag_share) + 1e-9))
            for name in LABELS_IN_ORDER if name != LABEL_NAMES[RiskLabel.NO_RISK]}


def sideways_collision_budget(quota: dict[str, int], max_share: float) -> int:
    """How many of a unit's collision samples may move sideways: ``max_share`` of its collision quota."""
    return int(np.floor(quota.get(LABEL_NAMES[RiskLabel.COLLISION], 0) * max_share + 1e-9))


# Bin edges of the largest lateral offset that the balance below evens out across the scene labels, m.
LATERAL_BALANCE_EDGES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)


class LateralBalance:
    """Running counts of the chosen samples' largest lateral offsets, per label and bin, within one work unit.

    Why: the ego's sideways motion alone told the scene labels apart (collisions mostly in lane, illegal lane
    changes far over, legal ones in between: a probe on that one number read them at 0.45, chance 1/3). Each
    label takes, among a scene's candidates, those whose offset bin it holds least of so far against the
    labels' mean share, so their offset histograms are drawn toward one another as the unit fills. An order,
    not a filter: where a label has no candidate in a bin it needs, it takes what there is.

    ``ranked`` names the labels so ordered; the others are counted only. The synth job leaves collisions out:
    their sideways share is capped (``dataset.max_sideways_collision_share``), and ranked by the balance they
    spent that budget on a unit's first scenes and then waited for in-lane ones (1.55 times the scenes,
    67 against 100 samples/s), for a probe figure no better (0.439 against 0.443 with them counted only).
    """

    def __init__(self, labels, ranked=None, edges_m=LATERAL_BALANCE_EDGES_M):
        self.labels, self.edges_m = tuple(int(x) for x in labels), np.asarray(edges_m, float)
        self.ranked = self.labels if ranked is None else tuple(int(x) for x in ranked)
        self.counts = np.zeros((len(self.labels), len(self.edges_m) + 1))   # (labels, bins)

    def ranks(self, label) -> bool:
        """Whether ``label``'s rows are ordered by the balance (every label in ``labels`` is counted)."""
        return int(label) in self.ranked

    def bins(self, offsets_m: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.edges_m, np.abs(np.asarray(offsets_m, float)), side="right")

    def surplus(self, label, offsets_m: np.ndarray) -> np.ndarray:
        """(n,) how much more of ``label``'s samples so far lie in each offset's bin than the labels' mean
        share there (negative: the label lacks that bin). Add-one smoothed, so an empty unit ranks evenly."""
        shares = (self.counts + 1.0) / (self.counts.sum(1, keepdims=True) + self.counts.shape[1])
        gap = shares[self.labels.index(int(label))] - shares.mean(0)
        return gap[self.bins(offsets_m)]

    def add(self, label, offsets_m: np.ndarray) -> None:
        np.add.at(self.counts[self.labels.index(int(label))], self.bins(offsets_m), 1.0)


def select_scene_samples(arrays: dict[str, np.ndarray], rows: np.ndarray, remaining: dict[str, int], cap: int,
                         donor_label: np.ndarray | None = None, transplant_cap: int | None = None,
                         balance: LateralBalance | None = None) -> tuple[list[int], Counter]:
    """Pick rows of one scene (``rows`` in candidate order) against the ``remaining`` quotas (updated).

    ``remaining`` may hold a budget of sideways collisions under ``SIDEWAYS_COLLISIONS`` (updated too): once
    it is spent, only collisions that keep their lane are taken. ``donor_label`` (per row of ``arrays``; -1 for
    a path drawn on this scene) marks transplanted twins by the label their path had where it was drawn: a label
    takes them first (after the single-flag ones) while its budget ``TRANSPLANTED + name`` lasts, none without,
    at most ``transplant_cap`` per label (default ``cap``) beside the ``cap`` drawn here, whose own budget is
    ``DRAWN + name`` where given. With a ``balance`` (its counts updated), the labels it ranks order their
    rows by it instead of the fixed preference (no-risk sideways, collisions in lane first). Returns the
    chosen rows and the count of rows rejected for bad values (non-finite trajectories).
    """
    donor_label = (np.full(len(arrays["label"]), -1) if donor_label is None else np.asarray(donor_label))
    finite = np.ones(len(rows), bool)
    for name, value in arrays.items():
        if name.startswith("trajectory.") and np.issubdtype(value.dtype, np.floating):
            finite &= np.isfinite(value[rows]).all(-1)
    rejected = Counter()
    if not finite.all():
        rejected["non-finite trajectory"] += int((~finite).sum())
    chosen = []
    for label in RiskLabel:
        name = LABEL_NAMES[label]
        take = remaining.get(name, 0)
        if take <= 0:
            continue
        mine = rows[finite & (arrays["label"][rows] == label)]
        # Samples whose primary label is their only flag first (a collision that also speeds up and crosses a
        # line teaches three things at once), then candidate order.
        extra_flags = arrays["flags"][mine].sum(-1) - (label != RiskLabel.NO_RISK)
        # Against the ego-motion shortcut: without a balance, no-risk samples that move sideways (lane-change
        # twins) and collisions that stay in lane come first, so neither label is told by its lateral motion.
        offsets = (np.abs(arrays["feature.max_lateral_offset_m"][mine]) if "feature.max_lateral_offset_m" in arrays
                   else np.zeros(len(mine)))
        sideways = offsets > SIDEWAYS_M
        # The balance reads the offset as the path shows it, in the ego frame at t0 (a bend of the road
        # included), which is what a motion-only model meets; the sideways cap reads it from the lane.
        shown = np.abs(arrays["trajectory.y_m"][mine]).max(-1) if "trajectory.y_m" in arrays else offsets
        if balance is not None and balance.ranks(label):
            motion_rank = balance.surplus(label, shown)
        else:
            motion_rank = {RiskLabel.NO_RISK: ~sideways, RiskLabel.COLLISION: sideways}.get(
                label, np.zeros(len(mine), bool))
        twin = donor_label[mine] >= 0
        extra = extra_flags > 0
        # ``pick``: positions in ``mine``, in order of preference; each budget below keeps what fits in it.
        pick = np.lexsort((arrays["candidate_index"][mine], motion_rank, ~twin, extra_flags))
        # Transplanted twins only while their budget lasts (none without one), within their own per-scene cap;
        # the paths drawn here within theirs (the same path is never both).
        twin_cap = min(remaining.get(TRANSPLANTED + name, 0), cap if transplant_cap is None else transplant_cap)
        pick = pick[np.where(twin[pick], np.cumsum(twin[pick]) <= twin_cap,
                             np.cumsum(~twin[pick]) <= min(remaining.get(DRAWN + name, cap), cap))]
        # Samples with another flag only while the label's budget lasts (they come last in this order), and
        # for collisions sideways ones only while theirs lasts.
        budgets = [(MULTI_FLAG + name, extra)]
        if label == RiskLabel.COLLISION:
            budgets.append((SIDEWAYS_COLLISIONS, sideways))
        for key, counted in budgets:
            if key in remaining:
                pick = pick[~counted[pick] | (np.cumsum(counted[pick]) <= remaining[key])]
        pick = pick[:take]
        for key, counted in budgets + [(TRANSPLANTED + name, twin), (DRAWN + name, ~twin)]:
            if key in remaining:
                remaining[key] -= int(counted[pick].sum())
        mine, shown = mine[pick], shown[pick]
        remaining[name] -= len(mine)
        if balance is not None and int(label) in balance.labels:
            balance.add(label, shown)
        chosen.extend(int(r) for r in mine)
    return sorted(chosen, key=lambda r: int(arrays["candidate_index"][r])), rejected
