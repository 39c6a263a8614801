"""Transplanted twins: a kept candidate's path, exactly as drawn in its own scene's ego frame, scored on another
scene whose ego starts in the same state.

The donor's heading and speed go with its poses, as given trajectories (``GivenTrajectories``): read back
from the poses by the scoring's filters instead, a transplant's speed came out with another texture than a
drawn path's analytic one (peak jerk about 8 against 2-5 m/s^3, the step into the target scene's history
showing), and a gradient-boosting probe on the ego's speeds told transplants from drawn paths 90% of the time
and so the scene labels at 0.547 (0.469 with every speed read back from the poses alike). The rules still
read accelerations from the poses (``sim/scoring/kinematics``), so a given speed cannot hide what a path does.

Why: a candidate drawn for a risk is shaped by it (a collision path is aimed at a road user, a lane change
bends across a line), so the ego's motion alone tells the scene labels apart even when the pictures are never
looked at. A path moved to another scene keeps its motion to the centimetre, and there the rules may find
another label: a collision path that meets nobody on the new road is no risk, a calm lane keep that runs into
a slow lead there is a collision. Samples made so share their motion across the labels by construction.

The ego's t0 state must match (speed and longitudinal acceleration within tolerances), because the scoring
joins the path to the target scene's own history (:mod:`drivemrp.sim.scoring`, ``use_history``): a path that
starts at another speed would break at t0 and carry the break into its kinematics. The rules decide the
label on the target scene as for any given trajectory; nothing is assumed.

Donors are the kept candidates of the scenes seen so far in one work unit (a bounded pool, in a fixed order; the
current batch's included), so a unit's samples depend on its own scenes only, as resume and sharding need. A
donor is a random kept candidate of its label, so the motions of a label's donors are distributed as its own
samples' are.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np

from drivemrp.risk_labels import RiskLabel
from drivemrp.sim.synthesis.prepare import PreparedScenes
from drivemrp.sim.synthesis.sample_values import check_sample_arrays, declared_fields

# The labels that need the scene: twins move paths between them (the acceleration labels are motion itself).
SCENE_LABELS = (RiskLabel.NO_RISK, RiskLabel.COLLISION, RiskLabel.ILLEGAL_LANE_CHANGE)


@dataclasses.dataclass(frozen=True)
class Donor:
    """Where a transplanted path came from."""

    scene_id: str
    candidate_index: int
    label: int            # RiskLabel the rules gave the path on its own scene
    intent: int           # RiskLabel it was drawn for there


@dataclasses.dataclass
class _SceneDonors:
    scene_id: str
    ego_speed0_mps: float
    ego_accel0_mps2: float
    donors: list[Donor]
    x_m: np.ndarray       # (D, F)
    y_m: np.ndarray
    heading_rad: np.ndarray
    speed_mps: np.ndarray  # (D, F) the path's, not the scene's t0 speed


# What a donor carries over, per step (each (D, F) in the pool, (B, M, F) when drawn).
_CARRIED = ("x_m", "y_m", "heading_rad", "speed_mps")


class DonorPool:
    """The kept candidates of the last ``max_scenes`` scenes: up to ``per_scene_per_label`` of each label in
    ``labels`` per scene, in candidate order."""

    def __init__(self, labels: tuple[int, ...], per_scene_per_label: int, max_scenes: int):
        self.labels, self.per_scene_per_label = tuple(int(x) for x in labels), per_scene_per_label
        self.scenes: deque[_SceneDonors] = deque(maxlen=max_scenes)

    def add(self, arrays: dict[str, np.ndarray], scene_ids: list[str], prepared: PreparedScenes) -> None:
        """Add a synthesis batch's kept rows (``arrays`` as :class:`SynthBatch` holds them); ``scene_ids`` and
        ``prepared`` per scene of the call."""
        speed, accel, ok = (np.asarray(prepared.ego_speed0), np.asarray(prepared.ego_s_ddot0),
                            np.asarray(prepared.ok))
        for k, scene_id in enumerate(scene_ids):
            if not ok[k]:
                continue
            rows = []
            for label in self.labels:
                mine = np.flatnonzero((arrays["scene_index"] == k) & (arrays["label"] == label)
                                      & ~arrays["logged_future"])
                rows.extend(mine[np.argsort(arrays["candidate_index"][mine], kind="stable")]
                            [:self.per_scene_per_label])
            if not rows:
                continue
            rows = np.asarray(rows)
            donors = [Donor(scene_id, int(arrays["candidate_index"][r]), int(arrays["label"][r]),
                            int(arrays["intent"][r])) for r in rows]
            self.scenes.append(_SceneDonors(scene_id, float(speed[k]), float(accel[k]), donors,
                                            *(np.asarray(arrays[f"trajectory.{name}"][rows], np.float64)
                                              for name in _CARRIED)))

    def draw(self, scene_ids: list[str], prepared: PreparedScenes, paths_per_scene: int, speed_tolerance_mps: float,
             accel_tolerance_mps2: float, num_steps: int) -> tuple[dict[str, np.ndarray], list[list[Donor | None]]]:
        """Donor paths for each scene of a call: ``{"x_m", "y_m", "heading_rad", "speed_mps"}`` each (B, M, F)
        and the donors (None: padding).

        A scene takes paths of other scenes only, whose ego started within the tolerances of its own; the
        labels take turns (nearest state first within a label), so that no donor label crowds the others out.
        """
        B, M = len(scene_ids), paths_per_scene
        paths = {name: np.zeros((B, M, num_steps)) for name in _CARRIED}
        chosen: list[list[Donor | None]] = [[None] * M for _ in range(B)]
        speed, accel, ok = (np.asarray(prepared.ego_speed0), np.asarray(prepared.ego_s_ddot0),
                            np.asarray(prepared.ok))
        for k, scene_id in enumerate(scene_ids):
            if not ok[k]:
                continue
            by_label: dict[int, list[tuple[float, int, _SceneDonors, int]]] = {label: [] for label in self.labels}
            for order, entry in enumerate(self.scenes):
                dv, da = abs(entry.ego_speed0_mps - float(speed[k])), abs(entry.ego_accel0_mps2 - float(accel[k]))
                if entry.scene_id == scene_id or dv > speed_tolerance_mps or da > accel_tolerance_mps2:
                    continue
                closeness = dv / max(speed_tolerance_mps, 1e-9) + da / max(accel_tolerance_mps2, 1e-9)
                for j, donor in enumerate(entry.donors):
                    by_label[donor.label].append((closeness, order, entry, j))
            queues = [sorted(items, key=lambda item: (item[0], item[1], item[3])) for items in by_label.values()]
            slot = 0
            while slot < M and any(queues):
                for queue in queues:
                    if queue and slot < M:
                        _, _, entry, j = queue.pop(0)
                        for name in _CARRIED:
                            paths[name][k, slot] = getattr(entry, name)[j]
                        chosen[k][slot] = entry.donors[j]
                        slot += 1
        return paths, chosen


def score_transplants(scenes, prepared: PreparedScenes, scene_ids: list[str], pool: DonorPool, *, config, rules,
                      paths_per_scene: int, speed_tolerance_mps: float, accel_tolerance_mps2: float,
                      first_candidate_index: int, labels: tuple[int, ...]
                      ) -> tuple[dict[str, np.ndarray], list[Donor]]:
    """Score the pool's matching paths on each scene of a call; keep those that are feasible there and whose
    label there is one of ``labels`` and differs from the donor's own.

    Returns sample columns in the synthesis kernel's declaration (``SynthBatch.arrays``; ``candidate_index``
    from ``first_candidate_index`` + slot, so ids never meet a drawn candidate's; ``intent`` the donor's) and
    each kept row's donor.
    """
    from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories
    from drivemrp.sim.scoring.config import ScoringConfig

    future_t = np.asarray(scenes.time_s[0], np.float64)[scenes.current_index + 1:]
    paths, donors = pool.draw(scene_ids, prepared, paths_per_scene, speed_tolerance_mps, accel_tolerance_mps2,
                              len(future_t))
    flat = [d for row in donors for d in row]
    present = np.array([d is not None for d in flat])
    if not present.any():
        return {}, []
    # Without score's second pass over saturated candidates (ScoringConfig.exact_where_saturated): in queues most
    # transplants saturate the pre-filter, and re-scoring them more than doubled synth's main-process time.
    scores = score_trajectories(scenes, GivenTrajectories(time_s=future_t, **paths), rules=rules,
                                config=config, scene_ids=scene_ids, prepared=prepared,
                                scoring=ScoringConfig(exact_where_saturated=False))
    a = scores.arrays
    donor_label = np.array([d.label if d is not None else -1 for d in flat])
    keep = (present & a["feasible"] & np.asarray(prepared.ok)[a["scene_index"]]
            & np.isin(a["label"], labels) & (a["label"] != donor_label))
    rows = np.flatnonzero(keep)
    fields = declared_fields()
    out = {name: value[rows] for name, value in a.items() if name in fields}
    out["candidate_index"] = first_candidate_index + out["candidate_index"]
    out["intent"] = np.array([flat[r].intent for r in rows], np.int32)
    out["target_ok"] = np.ones(len(rows), bool)
    out["target_agent"] = np.full(len(rows), -1, np.int32)
    out["target_time_s"] = np.full(len(rows), np.nan, np.float32)
    out["logged_future"] = np.zeros(len(rows), bool)
    check_sample_arrays(out, "the transplanted twins")
    return out, [flat[r] for r in rows]
