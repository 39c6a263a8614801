"""The rule thresholds: defaults against nuPlan's metric definitions, and the ranges that
``configs/rules.yaml`` promises its readers, each bound accepted and a step beyond refused."""

import dataclasses
import re

import pytest

from drivemrp.config import config_from_dict, config_to_dict, load_yaml_mapping
from drivemrp.errors import ConfigError
from drivemrp.sim.rules.config import RulesConfig
from tests.conftest import REPO_ROOT

RULES_YAML = REPO_ROOT / "configs" / "rules.yaml"

# nuPlan (docs/nuplan-format.md, metric thresholds): ego_lon_acceleration -4.05 < a < 2.40 m/s2,
# drivable_area_compliance max_violation_threshold 0.3 m, at-fault collision classes.
NUPLAN_DEFAULTS = {"max_longitudinal_accel_mps2": 2.40, "min_longitudinal_accel_mps2": -4.05,
                   "drivable_tolerance_m": 0.3,
                   "collision_label_classes": ("stopped_track", "active_front", "active_lateral_multi_lane")}
# The risk rules (docs/risk-rules.md): sustained at least 0.5 s; contact within 0.3 m; solid, double solid and the
# road edge are not to be crossed. The feasibility filter's limits and no reversing.
DESIGN_DEFAULTS = {"accel_min_duration_s": 0.5, "collision_margin_m": 0.3,
                   "illegal_line_types": ("solid", "double_solid", "road_edge"), "feasible_max_accel_mps2": 8.0,
                   "feasible_max_jerk_mps3": 25.0, "feasible_max_curvature_per_m": 0.3, "allow_reversing": False}


def test_defaults_are_nuplans_and_the_designs():
    assert {k: getattr(RulesConfig(), k) for k in NUPLAN_DEFAULTS} == NUPLAN_DEFAULTS
    assert {k: getattr(RulesConfig(), k) for k in DESIGN_DEFAULTS} == DESIGN_DEFAULTS
    assert set(NUPLAN_DEFAULTS) | set(DESIGN_DEFAULTS) == {f.name for f in dataclasses.fields(RulesConfig)}


def test_the_shipped_file_holds_the_defaults():
    assert config_from_dict(RulesConfig, load_yaml_mapping(RULES_YAML), source=str(RULES_YAML)) == RulesConfig()


def _documented_ranges() -> dict[str, tuple[float, float]]:
    """``key: value  # ...; [low, high]`` comments of configs/rules.yaml."""
    ranges = {}
    for line in RULES_YAML.read_text().splitlines():
        match = re.match(r"(\w+):.*#.*\[(-?[\d.]+), (-?[\d.]+)\]\s*$", line)
        if match:
            ranges[match.group(1)] = (float(match.group(2)), float(match.group(3)))
    return ranges


@pytest.mark.parametrize("key", sorted(_documented_ranges()))
def test_each_documented_range_is_the_one_enforced(key):
    low, high = _documented_ranges()[key]
    for value in (low, high):
        assert getattr(config_from_dict(RulesConfig, {key: value}, source="test"), key) == value
    for value in (low - 0.01, high + 0.01):
        with pytest.raises(ConfigError, match=key):
            config_from_dict(RulesConfig, {key: value}, source="test")


def test_every_number_has_a_documented_range():
    numbers = {f.name for f in dataclasses.fields(RulesConfig) if f.type in ("float", float)}
    assert numbers == set(_documented_ranges())


@pytest.mark.parametrize("key, value, message", [
    ("collision_label_classes", ["active_front", "active_sideways"], "unknown \\['active_sideways'\\]"),
    ("illegal_line_types", ["solid", "zigzag"], "unknown \\['zigzag'\\]"),
])
def test_unknown_names_are_refused(key, value, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(RulesConfig, {key: value}, source="test")


def test_round_trip():
    config = config_from_dict(RulesConfig, {"illegal_line_types": ["road_edge"], "collision_label_classes": []},
                              source="test")
    assert config.illegal_line_types == ("road_edge",) and config.collision_label_classes == ()
    assert config_from_dict(RulesConfig, config_to_dict(config), source="test") == config


def test_a_rules_config_is_a_frozen_value():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RulesConfig().collision_margin_m = 1.0
