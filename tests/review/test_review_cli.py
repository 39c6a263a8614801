"""``drivemrp review ...`` through the CLI: exit codes and one-line errors."""

from __future__ import annotations

import json

import pytest

from drivemrp.cli import main

pytest.importorskip("fastapi")


def test_stats_export_and_label_studio_through_the_cli(dataset, tmp_path, capsys):
    assert main(["review", "stats", str(dataset)]) == 0
    assert "reviewed 0 of 30 samples" in capsys.readouterr().out
    assert main(["review", "stats", str(dataset), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == 30
    out = tmp_path / "reviewed"
    assert main(["review", "export", str(dataset), "--out", str(out)]) == 0
    assert "kept: 30" in capsys.readouterr().out and (out / "train.jsonl").is_file()
    assert main(["review", "export", str(dataset), "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    ls = tmp_path / "ls"
    assert main(["review", "export", str(dataset), "--out", str(ls), "--format", "label-studio"]) == 0
    assert "30 Label Studio task(s)" in capsys.readouterr().out
    assert main(["review", "import", str(dataset), "--format", "label-studio",
                 str(ls / "label_studio_tasks.json")]) == 0
    assert "imported 0" in capsys.readouterr().out
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["review", "import", str(dataset), "--format", "label-studio", str(tmp_path / "bad.json")]) == 2
    assert "bad.json: not JSON" in capsys.readouterr().err


def test_serve_refuses_an_open_address_without_a_token_and_a_short_token(dataset, capsys, monkeypatch):
    assert main(["review", "serve", str(dataset), "--host", "0.0.0.0"]) == 2
    assert "needs --token" in capsys.readouterr().err
    monkeypatch.setenv("DRIVEMRP_REVIEW_TOKEN", "short")
    assert main(["review", "serve", str(dataset), "--token"]) == 2
    assert "at least 16 characters" in capsys.readouterr().err
    assert main(["review", "serve", str(dataset), "--reviewer", "two words"]) == 2
    assert "reviewer 'two words'" in capsys.readouterr().err


def test_a_folder_that_is_not_a_dataset_is_a_one_line_error(tmp_path, capsys):
    assert main(["review", "stats", str(tmp_path / "nowhere")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["review", "stats", str(tmp_path)]) == 2
    assert "metadata.json: not found" in capsys.readouterr().err
    assert main(["review", "stats", str(tmp_path), "--set", "double_review_share=2"]) == 2
    assert "double_review_share" in capsys.readouterr().err


def test_config_show_review(capsys):
    assert main(["config", "show", "review"]) == 0
    assert "collision_distance_m: 0.2" in capsys.readouterr().out


def test_shipped_review_config_is_the_defaults():
    from drivemrp.cli_review import DEFAULT_REVIEW_CONFIG
    from drivemrp.config import load_config
    from drivemrp.review.review_config import ReviewConfig

    assert load_config(ReviewConfig, DEFAULT_REVIEW_CONFIG) == ReviewConfig()
