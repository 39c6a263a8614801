"""The reviewed dataset and the Label Studio round trip, read back by the stages that consume them."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ElementTree

import pytest

from tests.review.conftest import open_session

pytest.importorskip("fastapi")


def _decide_some(session):
    """accept, reject, relabel (no caption), relabel with an edited caption, and one disagreement."""
    ids, labels = session.index.ids, session.index.label
    accepted, rejected, relabelled, edited, disputed = ids[0], ids[1], ids[2], ids[3], ids[4]
    session.decide(accepted, reviewer="ann", decision="accept")
    session.decide(rejected, reviewer="ann", decision="reject", reason="picture unreadable")
    target = "collision" if labels[2] != "collision" else "no_risk"
    session.decide(relabelled, reviewer="ann", decision="relabel", label=target, reason="ends on the cyclist")
    caption = "#Scene description: a road.\n#Trajectory analysis: it drives.\n#Trajectory risk: The risk is no risk."
    session.decide(edited, reviewer="ann", decision="relabel" if labels[3] != "no_risk" else "accept",
                   label="no_risk" if labels[3] != "no_risk" else None, caption=caption)
    session.decide(disputed, reviewer="ann", decision="accept")
    session.decide(disputed, reviewer="ben", decision="reject", reason="duplicate")
    return {"accepted": accepted, "rejected": rejected, "relabelled": (relabelled, target), "edited": edited,
            "disputed": disputed, "caption": caption}


def test_export_leaves_out_rejects_and_disagreements_and_carries_human_labels(dataset, tmp_path):
    from drivemrp.eval.dataset_split import read_split
    from drivemrp.label_parser import parse_risk_label
    from drivemrp.review.reviewed_export import export_reviewed
    from drivemrp.risk_labels import primary_from_flags
    from drivemrp.vlm.inputs import InputConfig, read_split_rows

    session = open_session(dataset)
    picked = _decide_some(session)
    out = tmp_path / "reviewed"
    summary = export_reviewed(session, out)
    session.close()
    assert summary["left out: rejected"] == 1 and summary["left out: reviewers disagree"] == 1
    assert summary["kept"] == 30 - 2

    samples = {s.sample_id: s for split in ("train", "val", "test") for s in read_split(out, split)}
    assert picked["rejected"] not in samples and picked["disputed"] not in samples and len(samples) == 28
    relabelled, target = picked["relabelled"]
    assert samples[relabelled].label == target
    assert parse_risk_label(samples[relabelled].caption) == target          # the caption says the new label
    assert primary_from_flags(samples[relabelled].flags) == target          # flags agree with it
    assert samples[picked["edited"]].caption.strip() == picked["caption"]
    record = json.loads((samples[relabelled].folder / "trajectory.json").read_text())
    assert record["review"]["machine_label"] != target and record["rule_labels"]
    # Untouched samples are the same bytes; pictures are shared, not re-encoded.
    untouched = session.index.ids[10]
    split = session.index.split[10]
    for name in ("trajectory.json", "caption.txt", "bev.png"):
        assert (out / split / untouched / name).read_bytes() == (dataset / split / untouched / name).read_bytes()
    # The split records (what train / predict read) carry the new caption and label.
    rows = {row["id"]: row for split in ("train", "val", "test") for row in read_split_rows(out, split, InputConfig())}
    assert len(rows) == 28
    metadata = json.loads((out / "metadata.json").read_text())
    assert metadata["num_samples"] == 28
    assert sum(sum(c.values()) for c in metadata["counts"].values()) == 28
    assert metadata["review"]["rejected_by_reason"] == {"picture unreadable": 1, "duplicate": 1}  # every verdict
    assert metadata["review"]["agreement"]["pairs"] == 1
    lf = json.loads((out / "llamafactory" / "drivemrp_train.json").read_text())
    assert all(row["id"] in samples for row in lf)


def test_export_refuses_a_non_empty_folder_and_can_drop_undecided(dataset, tmp_path):
    from drivemrp.errors import DriveMRPError
    from drivemrp.review.reviewed_export import export_reviewed

    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    session = open_session(dataset, "export_undecided=drop")
    with pytest.raises(DriveMRPError, match="not empty"):
        export_reviewed(session, tmp_path / "full")
    with pytest.raises(DriveMRPError, match="no sample"):
        export_reviewed(session, tmp_path / "empty")
    session.decide(session.index.ids[0], reviewer="ann", decision="accept")
    assert export_reviewed(session, tmp_path / "one")["kept"] == 1
    session.close()


def test_label_studio_round_trip(dataset, tmp_path):
    from drivemrp.review.label_studio import export_label_studio, import_label_studio

    session = open_session(dataset)
    summary = export_label_studio(session, tmp_path / "ls", image_url_prefix="/data/local-files/?d=ds/")
    tasks = json.loads((tmp_path / "ls" / "label_studio_tasks.json").read_text())
    assert summary["tasks"] == len(tasks) == 30
    config = ElementTree.fromstring((tmp_path / "ls" / "labeling_config.xml").read_text())
    controls = {element.get("name"): element.tag for element in config.iter() if element.get("name")}
    assert controls == {"bev": "Image", "front_view": "Image", "caption": "Text", "rules": "Text",
                        "verdict": "Choices", "risk": "Choices", "reason": "TextArea", "caption_edit": "TextArea"}
    assert {c.get("value") for c in config.iter("Choice")} >= {"accept", "reject", "collision", "no_risk"}
    for field in ("bev", "front_view", "caption", "sample_id"):
        assert any(f"${field}" == e.get("value") for e in config.iter()), field
    assert tasks[0]["data"]["bev"].startswith("/data/local-files/?d=ds/")
    assert tasks[0]["predictions"][0]["result"][0]["value"]["choices"] == [tasks[0]["data"]["machine_label"]]

    # What Label Studio exports after two annotators worked: ids, completed_by, result items, a cancelled one.
    def result(verdict, risk=None, reason=None):
        items = [{"from_name": "verdict", "to_name": "bev", "type": "choices", "value": {"choices": [verdict]}}]
        if risk:
            items.append({"from_name": "risk", "to_name": "bev", "type": "choices", "value": {"choices": [risk]}})
        if reason:
            items.append({"from_name": "reason", "to_name": "bev", "type": "textarea", "value": {"text": [reason]}})
        return items

    first, second, third = tasks[0], tasks[1], tasks[2]
    other = "collision" if second["data"]["machine_label"] != "collision" else "no_risk"
    first["annotations"] = [{"id": 11, "completed_by": {"email": "ann@example.com"}, "result": result("accept"),
                             "was_cancelled": False, "created_at": "2026-12-17T10:00:00.000Z"}]
    second["annotations"] = [{"id": 12, "completed_by": 7, "result": result("accept", other),
                              "was_cancelled": False, "created_at": "2026-12-17T10:01:00.000Z"}]
    third["annotations"] = [{"id": 13, "completed_by": 7, "result": result("reject", reason="blurry"),
                             "was_cancelled": False},
                            {"id": 14, "completed_by": 8, "result": [], "was_cancelled": True}]
    for number, task in enumerate(tasks):
        task["id"] = 100 + number
    exported = tmp_path / "ls-export.json"
    exported.write_text(json.dumps(tasks))
    counts = import_label_studio(session, exported)
    assert counts["imported"] == 3 and counts["cancelled or empty"] == 1 and counts["refused"] == 0
    events = {e.sample_id: e for e in session.store.events()}
    assert events[first["data"]["sample_id"]].decision == "accept"
    assert events[first["data"]["sample_id"]].reviewer == "ls:ann@example.com"
    assert (events[second["data"]["sample_id"]].decision, events[second["data"]["sample_id"]].label) == \
        ("relabel", other)
    assert (events[third["data"]["sample_id"]].decision, events[third["data"]["sample_id"]].reason) == \
        ("reject", "blurry")
    assert events[first["data"]["sample_id"]].origin == "label-studio"
    again = import_label_studio(session, exported)          # importing the same export twice adds nothing
    assert again["imported"] == 0 and again["already imported"] == 3
    assert len(session.store.events()) == 3
    session.close()
