"""The review server and its exports as an attacker met them: framing, oversized or unsized bodies, a port out
of range, tokens that cannot travel in a header, exports that would overwrite or land inside the dataset."""

from __future__ import annotations

import json

import pytest

from drivemrp.cli import main
from tests.review.conftest import client_for, open_session

pytest.importorskip("fastapi")


def test_every_answer_forbids_framing(dataset):
    session = open_session(dataset)
    client = client_for(session)
    for path in ("/", "/api/health", "/api/samples/nope"):
        response = client.get(path)
        assert response.headers["X-Frame-Options"] == "DENY", path
        assert "frame-ancestors 'none'" in response.headers["Content-Security-Policy"], path
    assert client_for(session, token="s3cret-token-0123456789").get("/api/stats").headers["X-Frame-Options"] == "DENY"


def test_a_body_over_the_limit_or_without_a_length_is_refused_unread(dataset):
    from drivemrp.review.web_app import MAX_BODY_BYTES

    session = open_session(dataset)
    client = client_for(session)
    sample_id = session.index.ids[0]
    url = f"/api/samples/{sample_id}/decisions"
    big = json.dumps({"reviewer": "a", "decision": "accept", "note": "x" * (MAX_BODY_BYTES + 1)})
    assert client.post(url, content=big, headers={"Content-Type": "application/json"}).status_code == 413

    def chunks():   # no Content-Length: sent chunked
        yield json.dumps({"reviewer": "a", "decision": "accept"}).encode()

    assert client.post(url, content=chunks(), headers={"Content-Type": "application/json"}).status_code == 411
    assert session.store.events() == []
    assert client.post(url, json={"reviewer": "a", "decision": "accept"}).status_code == 200


@pytest.mark.parametrize("token, message", [(" " * 20, "printable ASCII without spaces"),
                                            ("caf\u00e9-token-0123456789", "printable ASCII without spaces"),
                                            ("tab\tinside-0123456789", "printable ASCII without spaces")])
def test_a_token_that_cannot_travel_in_a_header_is_refused(dataset, capsys, monkeypatch, token, message):
    monkeypatch.setattr("uvicorn.run", lambda *a, **k: pytest.fail("the server started"))
    monkeypatch.setenv("DRIVEMRP_REVIEW_TOKEN", token)
    assert main(["review", "serve", str(dataset), "--token"]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("port", ["99999", "0", "-1"])
def test_a_port_out_of_range_is_one_line(dataset, capsys, monkeypatch, port):
    monkeypatch.setattr("uvicorn.run", lambda *a, **k: pytest.fail("the server started"))
    assert main(["review", "serve", str(dataset), "--port", port]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected a TCP port" in err[0]


@pytest.mark.parametrize("fmt", ["label-studio", "dataset"])
def test_an_export_never_overwrites_and_never_lands_in_the_dataset(dataset, tmp_path, capsys, fmt):
    a_file = tmp_path / "a-file"
    a_file.write_text("keep me")
    used = tmp_path / "used"
    used.mkdir()
    (used / "earlier.json").write_text("an earlier export")
    for out, message in [(a_file, "is a file"), (used, "exists and is not empty"),
                         (dataset / "sub", "inside the dataset under review")]:
        assert main(["review", "export", str(dataset), "--format", fmt, "--out", str(out)]) == 2, (fmt, out)
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (fmt, err)
    assert a_file.read_text() == "keep me" and (used / "earlier.json").read_text() == "an earlier export"
    assert not (dataset / "sub").exists()


@pytest.mark.parametrize("body", ['{"reviewer": "a", "decision": NaN}', '{"reviewer": NaN, "decision": "accept"}',
                                  '{"reviewer": "a", "decision": "accept", "note": Infinity}', "[NaN]"])
def test_nan_in_a_body_is_a_422_naming_the_field_not_a_bare_500(dataset, body):
    from fastapi.testclient import TestClient

    from drivemrp.review.web_app import create_app

    session = open_session(dataset)
    client = TestClient(create_app(session), raise_server_exceptions=False, base_url="http://127.0.0.1:8765")
    response = client.post(f"/api/samples/{session.index.ids[0]}/decisions", content=body,
                           headers={"Content-Type": "application/json"})
    assert response.status_code == 422 and response.json()["detail"][0].startswith("body")
    assert session.store.events() == []
