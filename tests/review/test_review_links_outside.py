"""A sample file that is a link leading out of the dataset is never read, served or exported: not the caption,
not the trajectory record, not an image (the API answers with the reason, not a bare 500)."""

from __future__ import annotations

import pytest

from drivemrp.errors import DriveMRPError
from tests.review.conftest import client_for, open_session

pytest.importorskip("fastapi")

SECRET = "TOP SECRET: not part of any dataset"


def _link_out(dataset, session, tmp_path, name: str, position: int = 0) -> str:
    secret = tmp_path / f"outside-{name}"
    secret.write_text(SECRET)
    sample_id = session.index.ids[position]
    path = dataset / str(session.index.split[position]) / sample_id / name
    path.unlink()
    path.symlink_to(secret)
    return sample_id


@pytest.mark.parametrize("name", ["caption.txt", "trajectory.json"])
def test_the_api_does_not_serve_a_text_file_linking_out(dataset, tmp_path, name):
    session = open_session(dataset)
    sample_id = _link_out(dataset, session, tmp_path, name)
    response = client_for(session).get(f"/api/samples/{sample_id}")
    assert response.status_code == 403 and SECRET not in response.text
    assert "leaves" in response.json()["detail"]


def test_the_api_refuses_an_image_linking_out_with_its_reason(dataset, tmp_path):
    session = open_session(dataset)
    sample_id = _link_out(dataset, session, tmp_path, "bev.png")
    response = client_for(session).get(f"/api/samples/{sample_id}/images/bev.png")
    assert response.status_code == 403 and SECRET not in response.text and "leaves" in response.json()["detail"]


@pytest.mark.parametrize("name", ["caption.txt", "trajectory.json", "front_view.png"])
def test_the_export_leaves_out_a_sample_with_a_file_linking_out(dataset, tmp_path, name):
    from drivemrp.review.reviewed_export import export_reviewed

    session = open_session(dataset)
    _link_out(dataset, session, tmp_path, name, position=3)
    out = tmp_path / "reviewed"
    summary = export_reviewed(session, out)
    assert summary["left out: a file links outside the dataset"] == 1
    for path in out.rglob("*"):
        assert not path.is_symlink()
        if path.is_file():
            assert SECRET.encode() not in path.read_bytes(), path


def test_opening_a_dataset_with_a_link_out_is_a_one_line_error_or_leaves_it_unread(dataset, tmp_path):
    session = open_session(dataset)
    _link_out(dataset, session, tmp_path, "caption.txt")
    session.close()
    try:
        again = open_session(dataset)
    except DriveMRPError as exc:
        assert "leaves" in str(exc) and "\n" not in str(exc)
    else:
        response = client_for(again).get(f"/api/samples/{again.index.ids[0]}")
        assert SECRET not in response.text
