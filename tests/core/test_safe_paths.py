"""No path built from an id or a relative path in a data file leaves its root (defect: path escape)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.dataset_format import dataset_file, sample_folder
from drivemrp.errors import DriveMRPError
from drivemrp.safe_paths import UnsafePathError, is_safe_name, is_safe_relative_path, resolve_inside

ESCAPES = ["../x", "../../../../escaped-0", "/etc/passwd", "a/../../b", "..", ".", "", "a\\..\\b", "/", "./../x"]


@pytest.mark.parametrize("name", ESCAPES + ["a/b", ".hidden", "-flag", "x" * 201, "ok\n", "é"])
def test_unsafe_names_are_refused(name):
    assert not is_safe_name(name)


@pytest.mark.parametrize("name", ["procedural-s0-0000001", "nuplan-2021.05.12.22.00.38_veh-35_01008_01518-1620",
                                  "av2-adcf7d18-315969904359876000", "a..b"])
def test_the_ids_our_sources_make_are_safe(name):
    assert is_safe_name(name)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(["a", "b", ".", "/", "\\", "-", "_", "~", "..", "/..", "../", "\x00", "/etc"]),
                max_size=12).map("".join))
def test_no_accepted_id_or_relative_path_leaves_its_root(tmp_path_factory, text):
    root = tmp_path_factory.getbasetemp() / "root"
    resolved_root = root.resolve()
    if is_safe_name(text):
        folder = sample_folder(root, "train", text, where="test")
        assert resolved_root / "train" in folder.resolve().parents
    try:
        target = dataset_file(root, text, what="image", where="test")
    except UnsafePathError:
        return
    assert target == resolved_root or resolved_root in target.parents
    if is_safe_relative_path(text):
        assert resolve_inside(root, text, what="p", where="t") == target


@pytest.mark.parametrize("text", ["..", "../x", "a/..", "a/../b", "a/../../b", "./../x", "a/b/../../..", "x/./../y",
                                  "a/b/c/../../../../d"])
def test_a_relative_path_with_a_parent_step_is_refused(text):
    """Data paths may not climb at all, even where they would land back inside (``a/../b``): the rule is checked
    on the text, before any root is known."""
    assert not is_safe_relative_path(text)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(["a", "b", ".", "/", "\\", "..", "../", "/..", "\x00"]), max_size=10).map("".join))
def test_an_accepted_relative_path_has_no_parent_step_and_no_root(text):
    if is_safe_relative_path(text):
        parts = Path(text).parts
        assert ".." not in parts and not text.startswith("/") and "\\" not in text and parts


def test_a_symlink_out_of_the_root_is_refused(tmp_path):
    (tmp_path / "root").mkdir()
    os.symlink(tmp_path, tmp_path / "root" / "link")
    with pytest.raises(UnsafePathError, match="leaves"):
        resolve_inside(tmp_path / "root", "link/secret.png", what="image", where="split.jsonl:1")


def _dataset_with_record(folder: Path, record: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "test.jsonl").write_text(json.dumps(record) + "\n")


@pytest.mark.parametrize("images", [["ABSOLUTE"], ["../outside/bev.png"], ["test/x/../../../outside/bev.png"]])
def test_split_file_image_paths_outside_the_dataset_are_refused(tmp_path, images):
    from drivemrp.vlm.inputs import InputConfig, read_split_rows

    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "bev.png").write_bytes(b"not read")
    images = [str(outside / "bev.png") if p == "ABSOLUTE" else p for p in images]
    record = {"id": "x", "images": images, "messages": [{}, {"content": [{"text": "a"}]}]}
    _dataset_with_record(tmp_path / "data", record)
    with pytest.raises(DriveMRPError, match="test.jsonl:1: image .* (absolute|leaves)"):
        read_split_rows(tmp_path / "data", "test", InputConfig(front_view=False))


@pytest.mark.parametrize("sample_id", ["../../x", "/tmp/x", ".."])
def test_split_ids_that_climb_out_are_refused_by_train_predict_and_eval(tmp_path, sample_id):
    from drivemrp.eval.dataset_split import read_split
    from drivemrp.vlm.inputs import InputConfig, read_split_rows

    target = tmp_path / "x"
    target.mkdir()
    (target / "caption.txt").write_text("secret")
    (target / "trajectory.json").write_text('{"label": "no_risk"}')
    record = {"id": sample_id, "images": [], "messages": [{}, {"content": [{"text": "a"}]}]}
    _dataset_with_record(tmp_path / "data" / "a", record)
    with pytest.raises(DriveMRPError, match="sample id .* not a safe name"):
        read_split(tmp_path / "data" / "a", "test")
    with pytest.raises(DriveMRPError, match="sample id .* not a safe name"):
        read_split_rows(tmp_path / "data" / "a", "test", InputConfig(trajectory="waypoints"))


@pytest.mark.parametrize("reader", ["eval", "vlm"])
def test_a_non_utf8_byte_in_a_split_file_is_a_one_line_error(tmp_path, reader):
    from drivemrp.eval.dataset_split import read_split
    from drivemrp.vlm.inputs import InputConfig, read_split_rows

    (tmp_path / "test.jsonl").write_bytes(b'{"id": "a\xff"}\n')
    with pytest.raises(DriveMRPError, match=r"test.jsonl:1: not UTF-8"):
        if reader == "eval":
            read_split(tmp_path, "test")
        else:
            read_split_rows(tmp_path, "test", InputConfig())


@pytest.mark.parametrize("text, safe", [("a/b.png", True), ("images/front.jpg", True), ("x", True),
                                        ("/etc/passwd", False), ("", False), (None, False), (5, False),
                                        (b"a/b.png", False), ("a\\b.png", False), ("a\x00b", False)])
def test_which_relative_paths_are_safe(text, safe):
    assert is_safe_relative_path(text) is safe


def test_resolve_inside_returns_the_path_inside_and_refuses_the_rest(tmp_path):
    root = tmp_path / "root"
    (root / "a").mkdir(parents=True)
    assert resolve_inside(root, "a/b.png", what="image", where="t") == (root / "a" / "b.png").resolve()
    assert resolve_inside(root, "a", what="image", where="t") == (root / "a").resolve()
    for bad, reason in (("", "not a relative path"), (5, "not a relative path"), (None, "not a relative path"),
                        ("a\x00b", "not a relative path"), ("/etc/passwd", "absolute"), ("a\\b.png", "absolute"),
                        ("../x", "leaves")):
        with pytest.raises(UnsafePathError, match=reason):
            resolve_inside(root, bad, what="image", where="t")
