import dataclasses
import typing

import pytest
import yaml

from drivemrp.config import config_from_dict, config_to_dict, load_config
from drivemrp.errors import ConfigError
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.rules.config import RulesConfig
from tests.conftest import REPO_ROOT

SCENES_YAML = REPO_ROOT / "configs" / "scenes" / "procedural.yaml"
RULES_YAML = REPO_ROOT / "configs" / "rules.yaml"


def test_shipped_yaml_files_match_the_dataclass_defaults():
    from drivemrp.sim.synthesis.config import SimulatorConfig

    assert load_config(ProceduralSceneConfig, SCENES_YAML) == ProceduralSceneConfig()
    assert load_config(RulesConfig, RULES_YAML) == RulesConfig()
    assert load_config(SimulatorConfig, REPO_ROOT / "configs" / "sim.yaml") == SimulatorConfig()
    from drivemrp.sim.sources.export_config import SceneExportConfig

    assert load_config(SceneExportConfig, REPO_ROOT / "configs" / "scenes" / "export.yaml") == SceneExportConfig()


def test_rules_overrides_route_to_the_rules_config():
    from drivemrp.sim.synthesis.config import load_simulator_configs

    sim, rules = load_simulator_configs(None, RULES_YAML, ["rules.collision_margin_m=0.5",
                                                           "categories.candidates_per_category=3"])
    assert rules.collision_margin_m == 0.5 and sim.categories.candidates_per_category == 3
    with pytest.raises(ConfigError, match="rules.bogus|bogus"):
        load_simulator_configs(None, RULES_YAML, ["rules.bogus=1"])


def test_rules_defaults_are_the_design_thresholds():
    rules = load_config(RulesConfig, RULES_YAML)
    assert rules.collision_margin_m == 0.3
    assert rules.max_longitudinal_accel_mps2 == 2.40
    assert rules.min_longitudinal_accel_mps2 == -4.05
    assert rules.accel_min_duration_s == 0.5
    assert rules.drivable_tolerance_m == 0.3


def test_set_overrides_a_single_nested_key():
    config = load_config(ProceduralSceneConfig, SCENES_YAML,
                         ["layout.lanes_ego_direction=[2, 3]", "traffic.truck_probability=0.5", "scenes_per_file=7"])
    assert config.layout.lanes_ego_direction == (2, 3)
    assert config.traffic.truck_probability == 0.5
    assert config.scenes_per_file == 7
    assert config.layout.lane_width_m == ProceduralSceneConfig().layout.lane_width_m
    rules = load_config(RulesConfig, RULES_YAML, ["collision_margin_m=0.5"])
    assert rules.collision_margin_m == 0.5


def test_configs_are_frozen():
    config = ProceduralSceneConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.scenes_per_file = 3  # type: ignore[misc]


def _write(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, fragments", [
    ("layout:\n  lanes_ego_diretion: [2, 3]\n", ["bad.yaml", "unknown key 'layout.lanes_ego_diretion'"]),
    ("traffic:\n  truck_probability: 1.5\n", ["bad.yaml", "traffic.truck_probability", "[0.0, 1.0]", "1.5"]),
    ("traffic:\n  truck_probability: often\n", ["traffic.truck_probability", "expected a number", "'often'"]),
    ("scenes_per_file: 2.5\n", ["scenes_per_file", "expected an integer"]),
    ("layout:\n  lane_width_m: [3.8, 3.0]\n", ["layout.lane_width_m", "increasing order"]),
    ("layout:\n  lane_width_m: [3.0]\n", ["layout.lane_width_m", "list of 2"]),
    ("layout:\n  weights: {roundabout: 1.0}\n", ["layout", "roundabout"]),
    ("ego:\n  stopped_probability: true\n", ["ego.stopped_probability", "got True"]),
    ("layout: 3\n", ["section 'layout' must be a mapping"]),
    ("- a\n- b\n", ["bad.yaml", "mapping"]),
    ("layout: [unclosed\n", ["bad.yaml", "not valid YAML"]),
])
def test_bad_config_values_name_file_key_and_expectation(tmp_path, text, fragments):
    with pytest.raises(ConfigError) as info:
        load_config(ProceduralSceneConfig, _write(tmp_path, text))
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize("override, fragments", [
    ("layout.nope=1", ["--set layout.nope=1", "unknown key 'layout.nope'"]),
    ("limits.max_agents=-1", ["--set limits.max_agents=-1", "limits.max_agents", "[1, 1024]"]),
    ("layout.lanes_ego_direction.x=1", ["is a value, not a section"]),
    ("justakey", ["expected KEY=VALUE"]),
])
def test_bad_overrides_are_named(override, fragments):
    with pytest.raises(ConfigError) as info:
        load_config(ProceduralSceneConfig, SCENES_YAML, [override])
    for fragment in fragments:
        assert fragment in str(info.value)


def test_missing_config_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(RulesConfig, tmp_path / "absent.yaml")


def test_round_trip_through_plain_dict():
    config = load_config(ProceduralSceneConfig, None, ["ego.speed_mps=[1.0, 5.0]"])
    data = yaml.safe_load(yaml.safe_dump(config_to_dict(config)))
    assert config_from_dict(ProceduralSceneConfig, data, source="dict") == config


def test_every_field_is_documented_or_bounded():
    """A config key a user cannot understand is a bug: every leaf needs a doc or a range."""
    def leaves(cls, prefix=""):
        hints = typing.get_type_hints(cls)
        for field in dataclasses.fields(cls):
            if dataclasses.is_dataclass(hints[field.name]):
                yield from leaves(hints[field.name], prefix + field.name + ".")
            else:
                yield prefix + field.name, field
    from drivemrp.sim.synthesis.config import SimulatorConfig

    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.sim.sources.export_config import SceneExportConfig
    from drivemrp.vlm.train_config import TrainConfig

    for cls in (ProceduralSceneConfig, RulesConfig, SimulatorConfig, SynthConfig, SceneExportConfig, TrainConfig):
        for name, field in leaves(cls):
            if field.type in ("bool", bool):
                continue
            meta = field.metadata
            assert meta.get("doc") or meta.get("min") is not None or meta.get("max") is not None, name
