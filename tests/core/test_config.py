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


def test_every_stage_file_and_the_synth_composition_equal_the_code_defaults():
    from drivemrp.config import load_config_with_origins
    from drivemrp.render.render_config import RenderConfig
    from drivemrp.render.synth_config import SynthConfig

    assert load_config(RenderConfig, REPO_ROOT / "configs" / "render.yaml") == RenderConfig()
    config, origins = load_config_with_origins(SynthConfig, REPO_ROOT / "configs" / "synth" / "default.yaml")
    assert config == SynthConfig()
    assert origins["rules.collision_margin_m"].endswith("configs/rules.yaml")
    assert origins["bev.width_px"].endswith("configs/render.yaml#bev")
    assert origins["simulator.reference.step_m"].endswith("configs/sim.yaml")
    assert origins["simulator.categories.candidates_per_category"].endswith("configs/synth/default.yaml")
    assert origins["procedural.limits.dt_s"].endswith("configs/scenes/procedural.yaml")


def test_each_threshold_has_one_home_in_the_shipped_configs():
    """No rule threshold or stage setting is written in a job file: job files compose the stage files."""
    synth = yaml.safe_load((REPO_ROOT / "configs" / "synth" / "default.yaml").read_text())
    assert "rules" not in synth and "bev" not in synth and "front_view" not in synth and "procedural" not in synth
    assert set(synth["simulator"]) == {"categories"} and set(synth["simulator"]["categories"]) == {
        "candidates_per_category"}
    texts = {p: p.read_text() for p in (REPO_ROOT / "configs").rglob("*.yaml")}
    assert [p.name for p, text in texts.items() if "collision_margin_m" in text] == ["rules.yaml"]


def test_composed_stage_files_change_the_job_and_errors_name_the_stage_file(tmp_path):
    from drivemrp.config import load_config_with_origins
    from drivemrp.render.synth_config import SynthConfig

    (tmp_path / "rules.yaml").write_text("collision_margin_m: 0.7\n")
    (tmp_path / "job.yaml").write_text("compose:\n  rules: rules.yaml\nseed: 3\n")
    config, origins = load_config_with_origins(SynthConfig, tmp_path / "job.yaml", ["seed=4"])
    assert config.rules.collision_margin_m == 0.7 and config.seed == 4 and origins["seed"] == "--set seed=4"
    assert origins["rules.drivable_tolerance_m"] == "default"
    (tmp_path / "rules.yaml").write_text("collision_margin_m: -1\n")
    with pytest.raises(ConfigError, match=r"rules.yaml: key 'rules.collision_margin_m'"):
        load_config(SynthConfig, tmp_path / "job.yaml")
    (tmp_path / "job.yaml").write_text("compose:\n  seed: rules.yaml\n")
    with pytest.raises(ConfigError, match="compose.seed: not a section"):
        load_config(SynthConfig, tmp_path / "job.yaml")


def test_duplicate_yaml_keys_are_refused(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("collision_margin_m: 0.3\ndrivable_tolerance_m: 0.2\ncollision_margin_m: 0.9\n")
    with pytest.raises(ConfigError, match="duplicate key 'collision_margin_m' \\(line 3; first on line 1\\)"):
        load_config(RulesConfig, path)


def test_a_cross_field_error_from_set_blames_the_override_not_the_file():
    from drivemrp.render.synth_config import SynthConfig

    with pytest.raises(ConfigError, match=r"^--set dataset.split_ratios=\[0.5, 0.1, 0.1\]: section 'dataset'"):
        load_config(SynthConfig, REPO_ROOT / "configs" / "synth" / "default.yaml",
                    ["dataset.split_ratios=[0.5, 0.1, 0.1]"])


def test_list_values_are_described_in_plain_words():
    with pytest.raises(ConfigError, match="expected a list of 2 numbers in"):
        load_config(ProceduralSceneConfig, None, ["layout.lane_width_m=[1, x]"])
