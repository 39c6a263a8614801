"""``drivemrp dataset audit`` on a tiny real dataset: its numbers equal a direct computation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from PIL import Image

from drivemrp.cli import main
from tests.image_checks import assert_drawn_png


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("audit") / "ds"
    assert main(["synth", "--out", str(out), "--num-samples", "40", "--no-progress", "--workers", "1",
                 "--set", "dataset.work_units=2", "--set", "dataset.split_ratios=[0.6, 0.2, 0.2]",
                 "--set", "simulator.categories.candidates_per_category=6", "--set", "front_view.width_px=160",
                 "--set", "dataset.foreseeability=record"]) == 0
    return out


def _records(folder):
    rows = []
    for split in ("train", "val", "test"):
        for line in (folder / f"{split}.jsonl").read_text().splitlines():
            sample_id = json.loads(line)["id"]
            rows.append((split, sample_id, json.loads((folder / split / sample_id / "trajectory.json").read_text())))
    return rows


def test_audit_numbers_match_a_direct_computation(tiny_dataset, capsys):
    assert main(["dataset", "audit", str(tiny_dataset), "--probe-steps", "3", "--views", "bev", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    audit = json.loads((tiny_dataset / "audit" / "audit.json").read_text())
    rows = _records(tiny_dataset)
    assert summary["num_samples"] == len(rows) == 40
    # Label facts, recomputed from the records.
    risky = [r for _, _, r in rows if r["label"] != "no_risk"]
    single = sum(1 for r in risky if [k for k, v in r["labels"].items() if v and k != "no_risk"] == [r["label"]])
    assert summary["single_flag_share"] == pytest.approx(single / len(risky))
    per_label = [np.mean([[k for k, v in r["labels"].items() if v] == [name] for r in risky if r["label"] == name])
                 for name in {r["label"] for r in risky}]
    assert summary["single_flag_share_min_label"] == pytest.approx(min(per_label))
    collisions = [r for _, _, r in rows if r["label"] == "collision"]
    lateral = sum(abs(r["features"]["max_lateral_offset_m"]) > 1.0 for r in collisions) / len(collisions)
    assert summary["collision_lateral_share"] == pytest.approx(lateral)
    twins = [r for _, _, r in rows if r["transplanted_from"]]
    assert summary["transplanted_share"] == pytest.approx(len(twins) / len(rows))
    for name, by_donor in audit["labels"]["transplanted"].items():
        assert sum(by_donor.values()) == sum(1 for r in twins if r["label"] == name)
        assert name not in by_donor   # a twin's label differs from the one its path had where it was drawn
    # Foreseeable from t0: every record carries its label at constant velocity; the shares are recounted here.
    assert all(r["label_at_constant_velocity"] in r["labels"] for _, _, r in rows)
    same = [r["label_at_constant_velocity"] == r["label"] for _, _, r in rows]
    assert summary["foreseeable_share"] == pytest.approx(sum(same) / len(rows))
    assert summary["foreseeable_collision_share"] == pytest.approx(
        np.mean([r["label_at_constant_velocity"] == "collision" for r in collisions]))
    # The pixel probe's collision recall over the foreseeable collisions, from its stored test predictions.
    predictions = audit["pixel_probe"]["bev"]["test_predictions"]
    assert set(predictions) == {i for s, i, _ in rows if s != "train"}
    by_id = {i: r for _, i, r in rows}
    seen = [predictions[i] == "collision" for i in predictions
            if by_id[i]["label"] == by_id[i]["label_at_constant_velocity"] == "collision"]
    assert summary["pixel_probe_collision_recall_foreseeable"] == (pytest.approx(np.mean(seen)) if seen else None)
    # Its collision recall by kind, recounted from the records' collision rule (the partner at t0).
    by_kind = {}
    for i in predictions:
        record = by_id[i]
        if record["label"] != "collision":
            continue
        agent = record["rules"]["collision"]["collision_agent"]
        kinds = ["sideways" if abs(record["features"]["max_lateral_offset_m"]) > 1.0 else "in_lane",
                 "partner_standing" if agent["speed_mps"] < 0.5 else "partner_moving",
                 "partner_ahead" if agent["x_m"] > 0 else "partner_behind", "partner_" + agent["type"].replace(" ", "_")]
        for kind in kinds:
            by_kind.setdefault(kind, []).append(predictions[i] == "collision")
    assert by_kind, "the tiny dataset has collisions in val / test"
    reported = audit["pixel_probe"]["bev"]["collision_recall_by_kind"]
    assert set(reported) == set(by_kind)
    for kind, seen_kind in by_kind.items():
        assert reported[kind] == {"samples": len(seen_kind), "recall": pytest.approx(np.mean(seen_kind))}
    truth = [by_id[i]["label"] for i in predictions]
    assert summary["pixel_probe_accuracy"] == pytest.approx(
        np.mean([predictions[i] == t for i, t in zip(predictions, truth)]))
    # Background fraction, recomputed from the PNGs and the palette's background colour.
    from drivemrp.render.palette import BACKGROUND

    fractions = [float((np.asarray(Image.open(tiny_dataset / s / i / "bev.png").convert("RGB"))
                        == np.array(BACKGROUND[::-1])).all(-1).mean()) for s, i, _ in rows]
    assert summary["background_fraction_median"] == pytest.approx(float(np.median(fractions)))
    # The motion probe's accuracy is an accuracy over the val + test samples.
    probe = audit["motion_probe"]["all"]
    assert probe["samples_test"] == sum(1 for s, _, _ in rows if s != "train")
    assert 0.0 <= summary["ego_motion_probe_accuracy"] <= 1.0
    assert np.asarray(probe["confusion"]).sum() == probe["samples_test"]
    assert audit["pixel_probe"]["bev"]["steps"] >= 1
    assert "motion probe" in (tiny_dataset / "audit" / "audit.md").read_text().lower()
    for name in ("motion_probe_confusion.png", "flag_cooccurrence.png", "pixel_probe_bev_confusion.png"):
        assert_drawn_png(tiny_dataset / "audit" / name)
    assert summary["min_palette_delta_e"] >= 20


def _copy(dataset, tmp_path):
    import shutil

    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy, ignore=shutil.ignore_patterns("audit"))
    return copy


def _first_sample(folder):
    split_line = (folder / "train.jsonl").read_text().splitlines()[0]
    return folder / "train" / json.loads(split_line)["id"]


@pytest.mark.parametrize("damage, message", [
    (lambda ds: (_first_sample(ds) / "bev.png").unlink(), "bev.png: missing, for sample"),
    (lambda ds: (_first_sample(ds) / "front_view.png").write_bytes(b"GIF89a not a png"), "not a PNG file"),
    (lambda ds: (ds / "metadata.json").write_text(json.dumps(
        {k: v for k, v in json.loads((ds / "metadata.json").read_text()).items() if k != "config"})),
     "field 'config.bev' missing"),
], ids=["deleted-picture", "not-a-png", "metadata-without-config"])
def test_a_damaged_dataset_is_one_line_before_any_work(tiny_dataset, tmp_path, capsys, damage, message):
    dataset = _copy(tiny_dataset, tmp_path)
    damage(dataset)
    assert main(["dataset", "audit", str(dataset), "--probe-steps", "3", "--views", "bev"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (dataset / "audit").exists()           # refused before anything was written


def test_auditing_a_folder_that_is_not_there_creates_nothing(tmp_path, capsys):
    assert main(["dataset", "audit", str(tmp_path / "typo"), "--probe-steps", "3"]) == 2
    assert "dataset folder not found" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists()
