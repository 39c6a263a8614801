"""The ``drivemrp synth`` config (``configs/synth/default.yaml``): scenes -> simulator -> render -> dataset."""

from __future__ import annotations

import dataclasses
from typing import Literal

from drivemrp.config import mapping_setting, section, setting
from drivemrp.render.render_config import BevConfig, FrontViewConfig
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig



@dataclasses.dataclass(frozen=True)
class CaptionLlmConfig:
    """Optional rewrite of the template captions through an OpenAI-compatible chat endpoint."""

    url: str = setting("", doc="base URL, e.g. http://127.0.0.1:8000/v1 ('' = templates only)")
    model: str = setting("", doc="model name sent to the endpoint")
    api_key_env: str = setting("DRIVEMRP_CAPTION_API_KEY", doc="environment variable holding the key, if any")
    timeout_s: float = setting(30.0, min=0.1, max=600.0)
    retries: int = setting(2, min=0, max=10)
    temperature: float = setting(0.7, min=0.0, max=2.0)


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """How many samples, which label mix, which splits."""

    num_samples: int = setting(1000, min=1, max=100_000_000)
    label_mix: dict[str, float] = mapping_setting({name: 1.0 for name in LABELS_IN_ORDER}, min=0.0,
                                                  doc="relative share of each label (normalised)")
    split_ratios: tuple[float, float, float] = setting((0.8, 0.1, 0.1), min=0.0, max=1.0,
                                                       doc="train, val, test shares of the scenes (by log)")
    max_samples_per_scene_per_label: int = setting(2, min=1, max=10000, doc="spreads each label over scenes")
    max_sideways_collision_share: float = setting(
        0.5, min=0.0, max=1.0,
        doc="at most this share of each unit's collision quota may move more than 1 m sideways (a collision "
            "then is not told by a lane change's motion; in-lane collisions fill the rest, 1.0: no cap)")
    min_single_flag_share: float = setting(
        0.7, min=0.0, max=1.0,
        doc="at least this share of each unit's samples of each risky label carry that label's flag alone (a "
            "collision that also crosses a solid line is read as the crossing; 0.0: no floor)")
    single_flag_patience_scenes: int = setting(
        400, min=1, max=100_000_000,
        doc="after this many scenes a unit stops holding back samples with several flags (a scene source with few "
            "single-flag candidates; the metadata says where it happened)")
    balance_lateral_offsets: bool = setting(
        True, doc="no-risk and illegal-lane-change samples are chosen so that their largest lateral offsets (ego "
                  "frame) spread over bins as the three scene labels' do together, collisions' included, within "
                  "each unit: the sideways motion alone then tells the scene labels apart less (an order among a "
                  "scene's candidates, not a filter)")
    work_units: int = setting(16, min=1, max=100000, doc="independent parts of the run (the unit of resume and "
                                                         "sharding); changing it changes the dataset")
    min_scenes_per_unit: int = setting(40, min=1, max=100_000_000,
                                       doc="a finite scene source gets fewer units, so that each has at least "
                                           "this many scenes to fill its quota from")
    max_scenes_per_unit: int = setting(100000, min=1, max=100_000_000, doc="a unit stops here even if short")
    scenes_per_batch: int = setting(16, min=1, max=4096, doc="scenes per simulator call")
    missing_camera_image: Literal["skip", "no_front_view", "synthetic"] = setting(
        "skip", doc="a scene whose camera image file is missing: skip it, write samples without a front view, or "
                    "draw the synthetic view from the scene's own camera (as for procedural scenes)")
    png_compression: int = setting(1, min=0, max=9, doc="PNG zlib level (1 = fast, 9 = small)")
    logged_only: bool = setting(False, doc="a real-world risk set: each scene's logged drive itself, with the label "
                                           "the rules give it (hard braking, pull-aways, line clips as driven); "
                                           "label_mix does not apply, num_samples caps the total")
    write_plain_images: bool = setting(False, doc="also bev_plain.png / front_view_plain.png without the trajectory "
                                                  "(for training on numeric waypoints instead of the drawing)")
    caption_analysis: Literal["numbers", "verdicts"] = setting(
        "verdicts", doc="the captions' trajectory analysis: verdicts (each fact the label rests on first in words read "
                        "from the rule flags: brakes harshly or within the limits, across a solid line or not, runs "
                        "into a road user or stays clear; then its number: a tiny VLM learns the risk better from "
                        "them); numbers (the measured values only)")
    foreseeability: Literal["none", "record", "only"] = setting(
        "none", doc="the label with every road user kept at its t0 velocity (what a picture of t0 can foresee): none; "
                   "record: in each record as label_at_constant_velocity (a second scoring pass, about 6 % of "
                   "synth's time); only: recorded, and only samples whose label it keeps are chosen")

    def __post_init__(self):
        unknown = set(self.label_mix) - set(LABELS_IN_ORDER)
        if unknown:
            raise ValueError(f"label_mix: unknown labels {sorted(unknown)}; expected some of {list(LABELS_IN_ORDER)}")
        if sum(self.label_mix.values()) <= 0:
            raise ValueError("label_mix: the shares must not all be zero")
        if abs(sum(self.split_ratios) - 1.0) > 1e-6:
            raise ValueError(f"split_ratios: {list(self.split_ratios)} must sum to 1")

    def label_shares(self) -> dict[str, float]:
        total = sum(self.label_mix.values())
        return {name: self.label_mix.get(name, 0.0) / total for name in LABELS_IN_ORDER}


@dataclasses.dataclass(frozen=True)
class TransplantConfig:
    """Transplanted twins (sim/synthesis/transplants.py): kept paths scored on other scenes whose ego starts in the
    same state, so that no risk, collision and illegal lane change share their motion."""

    share: float = setting(
        0.67, min=0.0, max=1.0,
        doc="this share of each unit's no_risk, collision and illegal_lane_change quota are paths drawn on another "
            "scene where the rules gave them another of these labels (a unit draws scenes until they come, up to "
            "patience_scenes; 0: none; about 2/3 gives each label each kind of motion alike)")
    paths_per_scene: int = setting(64, min=1, max=4096, doc="donor paths scored on each scene")
    speed_tolerance_mps: float = setting(1.0, min=0.0, max=10.0,
                                         doc="a donor's ego speed at t0 within this of the scene's")
    accel_tolerance_mps2: float = setting(1.5, min=0.0, max=10.0,
                                          doc="a donor's ego longitudinal acceleration at t0 within this of the scene's")
    pool_scenes: int = setting(64, min=1, max=100000,
                               doc="donors come from the unit's last this-many scenes (the current batch included)")
    donors_per_scene_per_label: int = setting(4, min=1, max=1000, doc="kept paths of each label a scene gives the pool")
    max_per_scene_per_label: int = setting(
        4, min=1, max=10000,
        doc="transplanted twins of a label a scene may take, beside dataset.max_samples_per_scene_per_label drawn there")
    patience_scenes: int = setting(
        400, min=1, max=100_000_000,
        doc="after this many scenes a unit stops waiting for transplanted twins: paths drawn on their own scene fill "
            "the rest of its quota (the metadata says where it happened)")


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Scenes -> simulator -> render -> captions -> dataset. Sections as in the single-stage configs."""

    seed: int = setting(0, min=0, max=2**31 - 1, doc="scenes, candidates, wording and splits all follow it")
    workers: int = setting(0, min=0, max=1024, doc="render processes (0 = one per CPU core)")
    dataset: DatasetConfig = section(DatasetConfig)
    bev: BevConfig = section(BevConfig)
    front_view: FrontViewConfig = section(FrontViewConfig)
    caption_llm: CaptionLlmConfig = section(CaptionLlmConfig)
    transplants: TransplantConfig = section(TransplantConfig)
    procedural: ProceduralSceneConfig = section(ProceduralSceneConfig)
    # Fewer candidates per scene than `drivemrp simulate` (64): a dataset takes a few samples per scene and
    # label, so more scenes with fewer candidates each give more variety for the same simulator time.
    simulator: SimulatorConfig = dataclasses.field(default_factory=lambda: SimulatorConfig(
        categories=CategoryConfig(candidates_per_category=16)))
    rules: RulesConfig = section(RulesConfig)
