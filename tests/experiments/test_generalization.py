"""``experiment generalization``: the figures recomputed from its prediction files with scikit-learn, the expert
false-alarm rate from the records, and a rerun that keeps what was done."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import SHARED_DATA

COMMONROAD = SHARED_DATA / "commonroad"


def _labels_of(data_dir, split="test"):
    return {json.loads(line)["id"]: json.loads(line)["label"]
            for line in (data_dir / f"{split}.jsonl").read_text(encoding="utf-8").splitlines()}


def test_expert_false_alarms_count_risky_answers_on_calm_drives_only():
    from drivemrp.experiments.generalization import expert_false_alarms

    samples = [{"label": "no_risk", "predicted": "no_risk"}, {"label": "no_risk", "predicted": "collision"},
               {"label": "no_risk", "predicted": None}, {"label": "collision", "predicted": "collision"},
               {"label": "abnormal_deceleration", "predicted": "no_risk"}]
    assert expert_false_alarms(samples) == {"expert_drives": 3, "false_alarms": 1, "false_alarm_rate": 1 / 3,
                                            "risky_by_the_rules": 2}
    assert expert_false_alarms([])["false_alarm_rate"] is None


def test_pooled_scores_are_scikit_learns_over_all_sets():
    from sklearn.metrics import accuracy_score, f1_score, recall_score

    from drivemrp.experiments.generalization import pooled_scores
    from drivemrp.risk_labels import LABELS_IN_ORDER

    rng = np.random.default_rng(3)
    parts, truth, guess = [], [], []
    for size in (17, 30):
        labels = list(rng.choice(LABELS_IN_ORDER, size))
        predicted = [label if rng.random() < 0.5 else str(rng.choice(LABELS_IN_ORDER)) for label in labels]
        parts.append({"samples": size, "rougeL": float(rng.uniform(0, 50)),
                      "per_sample": [{"label": a, "predicted": b} for a, b in zip(labels, predicted)]})
        truth += labels
        guess += predicted
    got = pooled_scores(parts)
    present = list(LABELS_IN_ORDER)   # macro over the five labels, as eval's metric
    assert got["samples"] == 47
    assert got["accuracy"] == pytest.approx(100 * accuracy_score(truth, guess))
    assert got["macro_recall"] == pytest.approx(100 * recall_score(truth, guess, labels=present, average="macro",
                                                                   zero_division=0))
    assert got["macro_f1"] == pytest.approx(100 * f1_score(truth, guess, labels=present, average="macro",
                                                           zero_division=0))
    assert got["rougeL"] == pytest.approx((parts[0]["rougeL"] * 17 + parts[1]["rougeL"] * 30) / 47)


def test_a_folder_that_is_no_real_data_is_refused_naming_it(tmp_path):
    from drivemrp.errors import DriveMRPError
    from drivemrp.experiments.generalization import real_kind

    (tmp_path / "empty").mkdir()
    with pytest.raises(DriveMRPError, match="empty: neither CommonRoad scenarios"):
        real_kind(tmp_path / "empty")
    with pytest.raises(DriveMRPError, match="absent: no such folder"):
        real_kind(tmp_path / "absent")


def test_a_nuplan_folder_is_exported_with_its_maps_and_drawn_through_its_own_camera(tmp_path, monkeypatch):
    pytest.importorskip("pyogrio")
    from drivemrp.errors import DriveMRPError
    from drivemrp.experiments.generalization import _export, _real_dataset, _scene_count, nuplan_maps_root, real_kind
    from drivemrp.sim.sources.nuplan import fixture_writer

    root = tmp_path / "nuplan"
    fixture_writer.write_dataset(root, images=False)    # a log DB and its GeoPackage map, no camera photos
    assert real_kind(root) == "nuplan" and nuplan_maps_root(root) == root / "maps"
    bare = tmp_path / "bare"
    bare.mkdir()
    (root / "data").rename(bare / "data")
    monkeypatch.delenv("NUPLAN_MAPS_ROOT", raising=False)
    with pytest.raises(DriveMRPError, match="bare: nuPlan log DBs, but no maps"):
        nuplan_maps_root(bare)
    monkeypatch.setenv("NUPLAN_MAPS_ROOT", str(root / "maps"))
    scenes = tmp_path / "scenes"
    _export(bare, "nuplan", scenes, 1.0, 1, False)
    assert _scene_count(scenes) > 0
    data = _real_dataset(scenes, tmp_path / "risk", num_samples=5, logged_only=False, seed=0, workers=1,
                         progress=False)
    metadata = json.loads((data / "metadata.json").read_text())
    assert metadata["num_samples"] > 0 and metadata["samples_without_front_view"] == 0
    samples = list((data / "test").iterdir())
    assert all((sample / "front_view.png").is_file() for sample in samples)
    # Drawn through the log's own CAM_F0 calibration, not the standard camera.
    from drivemrp.sim.scene.front_camera import standard_front_camera

    camera = json.loads((samples[0] / "trajectory.json").read_text())["camera"]
    assert not np.allclose(camera["camera_from_ego"], np.asarray(standard_front_camera().camera_from_ego), atol=1e-3)


@pytest.mark.slow   # trains, exports, synthesizes two real sets and predicts nine: the slow job
@pytest.mark.real_data(COMMONROAD, "the CommonRoad scenarios")
def test_the_table_is_what_its_prediction_files_say(dataset_dir, tmp_path, capsys):
    from sklearn.metrics import accuracy_score, f1_score, recall_score

    from drivemrp.cli import main
    from drivemrp.label_parser import parse_risk_label
    from drivemrp.risk_labels import LABELS_IN_ORDER

    out = tmp_path / "generalization"
    argv = ["experiment", "generalization", "--data", str(dataset_dir), "--steps", "2", "--real", str(COMMONROAD),
            "--real-samples", "10", "--max-test-samples", "6", "--no-bertscore", "--no-progress", "--out", str(out),
            "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    line = json.loads(captured.out.strip().splitlines()[-1])
    assert "synth:" not in captured.err and "predict:" not in captured.err     # --no-progress: none of our bars
    result = json.loads((out / "generalization.json").read_text())
    assert line["real_scene_samples"] == result["real_scene_samples"] > 0
    assert line["train_steps"] == 2 and line["test_sets"] == ["commonroad"]
    for model, row in result["rows"].items():
        part = row["sets"]["commonroad"]
        truth = _labels_of(out / "real" / "commonroad" / "risk")
        preds = [json.loads(l) for l in (out / "preds" / model / "commonroad.jsonl").read_text().splitlines()]
        labels = [truth[p["id"]] for p in preds]
        guessed = [parse_risk_label(p["text"]) or "unparsed" for p in preds]
        assert part["samples"] == len(preds) == 6
        assert part["accuracy"] == pytest.approx(100 * accuracy_score(labels, guessed))
        present = list(LABELS_IN_ORDER)
        assert part["macro_recall"] == pytest.approx(100 * recall_score(labels, guessed, labels=present,
                                                                        average="macro", zero_division=0))
        assert part["macro_f1"] == pytest.approx(100 * f1_score(labels, guessed, labels=present, average="macro",
                                                                zero_division=0))
        expert_truth = _labels_of(out / "real" / "commonroad" / "expert")
        expert = [json.loads(l) for l in (out / "preds" / model / "commonroad-expert.jsonl").read_text().splitlines()]
        calm = [p for p in expert if expert_truth[p["id"]] == "no_risk"]
        alarms = sum(parse_risk_label(p["text"]) not in (None, "no_risk") for p in calm)
        assert row["expert"]["expert_drives"] == len(calm)
        assert row["expert"]["false_alarms"] == alarms
    table = (out / "generalization.md").read_text()
    tuned = result["rows"]["fine-tuned"]["sets"]["commonroad"]
    assert f"{tuned['accuracy']:.2f}" in table and "expert false alarms" in table

    # A rerun keeps the training and every prediction: the same figures.
    assert main(argv) == 0
    rerun = capsys.readouterr().out
    assert "in-domain training: done before, kept" in rerun
    assert json.loads(rerun.strip().splitlines()[-1]) == line
