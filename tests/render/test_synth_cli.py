import yaml

from drivemrp.cli import main
from drivemrp.config import load_config
from drivemrp.render.synth_config import SynthConfig
from tests.conftest import REPO_ROOT


def test_shipped_synth_config_is_the_defaults():
    assert load_config(SynthConfig, REPO_ROOT / "configs" / "synth" / "default.yaml") == SynthConfig()
    assert SynthConfig().simulator.categories.candidates_per_category == 16


def test_config_show_synth_applies_overrides(capsys):
    assert main(["config", "show", "synth", "--set", "dataset.num_samples=5"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert shown["dataset"]["num_samples"] == 5 and shown["bev"]["width_px"] == 256


def test_bad_source_and_missing_scene_folder_are_one_line_errors(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "a"), "--source", "nuplan"]) == 2
    assert "expected 'procedural' or 'scenes DIR'" in capsys.readouterr().err
    assert main(["synth", "--out", str(tmp_path / "b"), "--source", "scenes", str(tmp_path / "none")]) == 2
    assert "not a folder of scene files" in capsys.readouterr().err


def test_bad_config_value_names_the_key(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "c"), "--set", "bev.metres_per_pixel=-1"]) == 2
    err = capsys.readouterr().err
    assert "bev.metres_per_pixel" in err and "out of range" in err
