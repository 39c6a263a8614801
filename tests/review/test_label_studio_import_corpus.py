"""``review import`` of Label Studio exports that are wrong in every way seen: each bad task or annotation is a
counted 'malformed' with a line naming its field, never a traceback and never a silent accept."""

from __future__ import annotations

import json

import pytest

from tests.review.conftest import open_session

pytest.importorskip("fastapi")


def _verdict(choices, **more):
    return [{"from_name": "verdict", "to_name": "bev", "type": "choices", "value": {"choices": choices}},
            *more.get("extra", [])]


BAD_ANNOTATIONS = {   # annotation -> what its problem line must name
    "a string": ("not an annotation", "expected an object"),
    "result an object": ({"id": 1, "result": {"verdict": "accept"}}, "'result' is dict"),
    "result item a string": ({"id": 2, "result": ["accept"]}, "'result' item is str"),
    "value a string": ({"id": 3, "result": [{"from_name": "verdict", "value": "accept"}]}, "'verdict' value is str"),
    "no choice": ({"id": 4, "result": _verdict([])}, "expected exactly one choice"),
    "two choices": ({"id": 5, "result": _verdict(["accept", "reject"])}, "expected exactly one choice"),
    "unknown verdict": ({"id": 6, "result": _verdict(["maybe"])}, "verdict 'maybe'"),
    "unknown risk": ({"id": 7, "result": _verdict(["accept"], extra=[
        {"from_name": "risk", "value": {"choices": ["wobbly"]}}])}, "risk 'wobbly'"),
    "reason a number": ({"id": 8, "result": _verdict(["reject"], extra=[
        {"from_name": "reason", "value": {"text": 5}}])}, "'reason' text 5"),
    "created_at malformed": ({"id": 9, "result": _verdict(["accept"]), "created_at": "yesterday"},
                             "created_at 'yesterday'"),
    "created_at a number": ({"id": 10, "result": _verdict(["accept"]), "created_at": 1734000000},
                            "created_at 1734000000"),
}


def _tasks(session):
    from drivemrp.review.label_studio import export_label_studio

    out = session.data_dir.parent / "ls"   # beside the dataset: an export never goes inside it
    export_label_studio(session, out, image_url_prefix="/files/")
    return json.loads((out / "label_studio_tasks.json").read_text())


@pytest.mark.parametrize("case", sorted(BAD_ANNOTATIONS))
def test_a_bad_annotation_is_counted_and_named_not_imported(dataset, tmp_path, case):
    from drivemrp.review.label_studio import import_label_studio

    session = open_session(dataset)
    tasks = _tasks(session)[:1]
    annotation, named = BAD_ANNOTATIONS[case]
    tasks[0]["annotations"] = [annotation]
    (tmp_path / "export.json").write_text(json.dumps(tasks))
    counts = import_label_studio(session, tmp_path / "export.json")
    assert counts["malformed"] == 1 and counts["imported"] == 0, counts
    assert len(counts["problems"]) == 1 and named in counts["problems"][0], counts["problems"]
    assert session.store.events() == []


@pytest.mark.parametrize("task, named", [
    ("a string", "task 0 is str"), (7, "task 0 is int"), ({"data": ["x"]}, "'data' is list"),
    ({"data": {}, "annotations": {"id": 1}}, "'annotations' is dict")])
def test_a_bad_task_is_counted_and_named(dataset, tmp_path, task, named):
    from drivemrp.review.label_studio import import_label_studio

    session = open_session(dataset)
    (tmp_path / "export.json").write_text(json.dumps([task]))
    counts = import_label_studio(session, tmp_path / "export.json")
    assert counts["malformed"] == 1 and named in counts["problems"][0]


def test_a_lone_choice_string_is_that_choice_and_annotations_without_ids_all_count(dataset, tmp_path):
    from drivemrp.review.label_studio import import_label_studio

    session = open_session(dataset)
    tasks = _tasks(session)[:2]
    tasks[0]["annotations"] = [{"result": _verdict("reject"), "completed_by": 1,
                                "created_at": "2026-12-17T10:00:00Z"}]
    tasks[1]["annotations"] = [{"result": _verdict(["accept"]), "completed_by": 1},
                               {"result": _verdict(["reject"]), "completed_by": 2}]   # two annotators, no ids
    (tmp_path / "export.json").write_text(json.dumps(tasks))
    counts = import_label_studio(session, tmp_path / "export.json")
    assert counts["imported"] == 3 and counts["malformed"] == 0, counts
    events = session.store.events()
    first = [e for e in events if e.sample_id == tasks[0]["data"]["sample_id"]]
    assert [e.decision for e in first] == ["reject"]                    # "reject" as a string is a reject
    assert first[0].time_utc == "2026-12-17T10:00:00.000+00:00"        # the annotation's own time, in UTC
    assert sorted(e.decision for e in events if e.sample_id == tasks[1]["data"]["sample_id"]) == ["accept", "reject"]
    again = import_label_studio(session, tmp_path / "export.json")
    assert again["imported"] == 0 and again["already imported"] == 3
