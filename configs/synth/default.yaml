# drivemrp synth: scenes -> simulator -> render -> captions -> the dataset folder (docs/reference/dataset-format.md).
# Its own keys have their defaults here; override any key with --set KEY=VALUE (e.g. --set dataset.num_samples=500).
# The stage sections come from their own files (one home per setting); this file holds only the job's
# own settings and its deliberate overrides. `drivemrp config show synth --origins` shows where each value came from.
compose:
  procedural: ../scenes/procedural.yaml
  simulator: ../sim.yaml
  rules: ../rules.yaml
  bev: ../render.yaml#bev
  front_view: ../render.yaml#front_view
seed: 0  # scenes, candidates, wording and splits all follow it; [0, 2147483647]
workers: 0  # render processes (0 = one per CPU core); [0, 1024]
dataset:  # How many samples, which label mix, which splits.
  num_samples: 1000  # [1, 100000000]
  label_mix: {no_risk: 1.0, collision: 1.0, abnormal_acceleration: 1.0, abnormal_deceleration: 1.0, illegal_lane_change: 1.0}  # relative share of each label (normalised); >= 0
  split_ratios: [0.8, 0.1, 0.1]  # train, val, test shares of the scenes (by log); [0.0, 1.0]
  max_samples_per_scene_per_label: 2  # spreads each label over scenes; [1, 10000]
  max_sideways_collision_share: 0.5  # at most this share of each unit's collision quota may move more than 1 m sideways (a collision then is not told by a lane change's motion; in-lane collisions fill the rest, 1.0: no cap); [0.0, 1.0]
  min_single_flag_share: 0.7  # at least this share of each unit's samples of each risky label carry that label's flag alone (a collision that also crosses a solid line is read as the crossing; 0.0: no floor); [0.0, 1.0]
  single_flag_patience_scenes: 400  # after this many scenes a unit stops holding back samples with several flags (a scene source with few single-flag candidates; the metadata says where it happened); [1, 100000000]
  balance_lateral_offsets: true  # no-risk and illegal-lane-change samples are chosen so that their largest lateral offsets (ego frame) spread over bins as the three scene labels' do together, collisions' included, within each unit: the sideways motion alone then tells the scene labels apart less (an order among a scene's candidates, not a filter)
  work_units: 16  # independent parts of the run (the unit of resume and sharding); changing it changes the dataset; [1, 100000]
  min_scenes_per_unit: 40  # a finite scene source gets fewer units, so that each has at least this many scenes to fill its quota from; [1, 100000000]
  max_scenes_per_unit: 100000  # a unit stops here even if short; [1, 100000000]
  scenes_per_batch: 16  # scenes per simulator call; [1, 4096]
  missing_camera_image: skip  # a scene whose camera image file is missing: skip it, write samples without a front view, or draw the synthetic view from the scene's own camera (as for procedural scenes)
  png_compression: 1  # PNG zlib level (1 = fast, 9 = small); [0, 9]
  write_plain_images: false  # also bev_plain.png / front_view_plain.png without the trajectory (for training on numeric waypoints instead of the drawing)
  caption_analysis: verdicts  # the captions' trajectory analysis: verdicts (each fact the label rests on first in words read from the rule flags: brakes harshly or within the limits, across a solid line or not, runs into a road user or stays clear; then its number: a tiny VLM learns the risk better from them); numbers (the measured values only)
  foreseeability: none  # the label with every road user kept at its t0 velocity (what a picture of t0 can foresee): none; record: in each record as label_at_constant_velocity (a second scoring pass, about 6 % of synth's time); only: recorded, and only samples whose label it keeps are chosen
transplants:  # Transplanted twins (sim/synthesis/transplants.py): kept paths scored on other scenes whose ego starts in the same state, so that no risk, collision and illegal lane change share their motion.
  share: 0.67  # this share of each unit's no_risk, collision and illegal_lane_change quota are paths drawn on another scene where the rules gave them another of these labels (a unit draws scenes until they come, up to patience_scenes; 0: none; about 2/3 gives each label each kind of motion alike); [0.0, 1.0]
  paths_per_scene: 64  # donor paths scored on each scene; [1, 4096]
  speed_tolerance_mps: 1.0  # a donor's ego speed at t0 within this of the scene's; [0.0, 10.0]
  accel_tolerance_mps2: 1.5  # a donor's ego longitudinal acceleration at t0 within this of the scene's; [0.0, 10.0]
  pool_scenes: 64  # donors come from the unit's last this-many scenes (the current batch included); [1, 100000]
  donors_per_scene_per_label: 4  # kept paths of each label a scene gives the pool; [1, 1000]
  max_per_scene_per_label: 4  # transplanted twins of a label a scene may take, beside dataset.max_samples_per_scene_per_label drawn there; [1, 10000]
  patience_scenes: 400  # after this many scenes a unit stops waiting for transplanted twins: paths drawn on their own scene fill the rest of its quota (the metadata says where it happened); [1, 100000000]
caption_llm:  # Optional rewrite of the template captions through an OpenAI-compatible chat endpoint.
  url: ''  # base URL, e.g. http://127.0.0.1:8000/v1 ('' = templates only)
  model: ''  # model name sent to the endpoint
  api_key_env: DRIVEMRP_CAPTION_API_KEY  # environment variable holding the key, if any
  timeout_s: 30.0  # [0.1, 600.0]
  retries: 2  # [0, 10]
  temperature: 0.7  # [0.0, 2.0]
simulator:
  categories:
    # A dataset takes a few samples per scene and label: more scenes with fewer candidates each give more
    # variety for the same simulator time (drivemrp simulate draws 64).
    candidates_per_category: 16
