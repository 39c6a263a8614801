# The review stage (drivemrp review, review/): which samples a person sees first, and how the export decides.
doubt:  # a sample is in doubt when a rule value lies within this band of the dataset's threshold
  collision_distance_m: 0.2  # minimum distance to a road user vs the collision margin; [0.0, 5.0]
  acceleration_mps2: 0.3  # peak acceleration / deceleration vs its threshold; [0.0, 5.0]
  sustained_s: 0.15  # time beyond a threshold vs the minimum duration; [0.0, 3.0]
  drivable_departure_m: 0.15  # distance outside the drivable area vs the tolerance; [0.0, 3.0]
  late_line_crossing_s: 0.3  # an illegal line crossed only in the horizon's last seconds; [0.0, 3.0]
doubt_first: true  # samples in doubt lead the queue, closest to a threshold first
double_review_share: 0.1  # share of samples a second reviewer also sees (agreement); [0.0, 1.0]
claim_s: 120.0  # a sample handed to one reviewer is not handed to another for this long; [0.0, 3600.0]
seed: 0  # the audit's stratified random order
reject_reasons:  # offered on the page (free text is always allowed)
  - label wrong, unclear which
  - picture unreadable
  - trajectory implausible
  - caption wrong
  - duplicate
export_undecided: keep  # keep | drop: samples nobody reviewed
export_disagreement: drop  # drop | latest: two reviewers who disagree
