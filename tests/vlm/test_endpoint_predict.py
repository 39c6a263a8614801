"""``predict --endpoint`` against a local OpenAI-compatible stub server (http.server on 127.0.0.1): what goes
over the wire, the split order under concurrency, retries on 429 / 500 / malformed answers, timeouts, resume,
the error log, a refused key, and the key never written anywhere."""

from __future__ import annotations

import base64
import hashlib
import json
import random
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from drivemrp.cli import main as cli_main
from drivemrp.label_parser import parse_risk_label
from drivemrp.vlm.endpoint_predict import errors_path, predict_with_endpoint
from drivemrp.vlm.inputs import InputConfig, read_split_rows
from drivemrp.vlm.predict import run_record_path

SECRET = "sk-test-0123456789abcdef-never-written"
ANSWERS = ["Risk: no risk.", "Risk: collision.", "Risk: abnormal acceleration."]


def _image_digest(content: list[dict]) -> str:
    """What identifies a sample in a request: the hash of its images' bytes."""
    digest = hashlib.sha256()
    for item in content:
        if item["type"] == "image_url":
            url = item["image_url"]["url"]
            assert url.startswith("data:image/png;base64,")
            digest.update(base64.b64decode(url.split(",", 1)[1]))
    return digest.hexdigest()


class StubServer:
    """Answers each sample with a text fixed by its images; ``script[digest]`` lists what to do on its first
    tries (an HTTP status such as '429' or '503', 'malformed', 'not-json', 'slow'), then it answers normally."""

    def __init__(self, *, delays: bool = False, require_key: str | None = None):
        self.requests: list[dict] = []
        self.script: dict[str, list[str]] = {}
        self.lock = threading.Lock()
        self.delays = random.Random(0) if delays else None
        self.require_key = require_key
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _send(self, status: int, body: bytes, headers: dict | None = None):
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                for name, value in (headers or {}).items():
                    self.send_header(name, value)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                digest = _image_digest(body["messages"][0]["content"])
                with stub.lock:
                    stub.requests.append({"path": self.path, "auth": self.headers.get("Authorization"),
                                          "body": body, "digest": digest})
                    actions = stub.script.get(digest, [])
                    action = actions.pop(0) if actions else "ok"
                    delay = stub.delays.uniform(0, 0.15) if stub.delays else 0.0
                if stub.require_key and self.headers.get("Authorization") != f"Bearer {stub.require_key}":
                    return self._send(401, b'{"error": "invalid api key"}')
                if action == "429":
                    return self._send(429, b'{"error": "rate limited"}', {"Retry-After": "0"})
                if action.isdigit():   # 500, 503, 400 ...
                    return self._send(int(action), b'{"error": "boom"}')
                if action == "malformed":
                    return self._send(200, b'{"choices": []}')
                if action == "not-json":
                    return self._send(200, b"<html>gateway</html>")
                if action == "slow":
                    time.sleep(1.5)
                time.sleep(delay)
                text = ANSWERS[int(digest, 16) % len(ANSWERS)]
                answer = {"id": "x", "object": "chat.completion",
                          "choices": [{"index": 0, "message": {"role": "assistant", "content": text}}]}
                return self._send(200, json.dumps(answer).encode())

        class Server(ThreadingHTTPServer):
            daemon_threads = True

            def handle_error(self, request, client_address):
                pass   # a client that gave up on a slow answer closed the socket: not the test's concern

        self.server = Server(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}/v1"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()

    def expected_text(self, digest: str) -> str:
        return ANSWERS[int(digest, 16) % len(ANSWERS)]


def _rows(dataset_dir, split="train"):
    return read_split_rows(dataset_dir, split, InputConfig(), with_answer=False)


def _digest_of_row(row) -> str:
    digest = hashlib.sha256()
    for path in row["images"]:
        digest.update(open(path, "rb").read())
    return digest.hexdigest()


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _no_secret_under(folder):
    for path in folder.rglob("*"):
        if path.is_file():
            assert SECRET.encode() not in path.read_bytes(), path


def test_answers_arrive_in_split_order_with_the_prompt_images_and_key(dataset_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("DRIVEMRP_TEST_KEY", SECRET)
    rows = _rows(dataset_dir)
    out = tmp_path / "preds.jsonl"
    with StubServer(delays=True) as server:
        summary = predict_with_endpoint(server.url, "served-vlm", str(dataset_dir), "train", out,
                                        api_key_env="DRIVEMRP_TEST_KEY", concurrency=6, progress=False)
    assert summary["predicted"] == len(rows) and summary["failed"] == 0
    records = _records(out)
    assert [r["id"] for r in records] == [r["id"] for r in rows]      # split order, though answers came out of it
    for row, record in zip(rows, records):
        assert record["text"] == server.expected_text(_digest_of_row(row))
        assert record["model"] == "served-vlm" and parse_risk_label(record["text"]) is not None
    request = server.requests[0]
    assert request["path"] == "/v1/chat/completions" and request["auth"] == f"Bearer {SECRET}"
    body = request["body"]
    assert body["model"] == "served-vlm" and body["temperature"] == 0.0 and body["max_tokens"] == 256
    content = body["messages"][0]["content"]
    assert [item["type"] for item in content] == ["image_url", "image_url", "text"]   # BEV, front view, prompt
    assert content[-1]["text"] == rows[0]["messages"][0]["content"][-1]["text"]
    assert len(server.requests) == len(rows)
    assert not errors_path(out).exists()
    assert "served-vlm" in run_record_path(out).read_text()
    _no_secret_under(tmp_path)


def test_retries_on_429_500_and_malformed_answers_then_succeeds(dataset_dir, tmp_path):
    rows = _rows(dataset_dir)[:6]
    out = tmp_path / "preds.jsonl"
    sleeps = []
    with StubServer() as server:
        digests = [_digest_of_row(r) for r in rows]
        server.script = {digests[0]: ["429", "500"], digests[2]: ["malformed"], digests[3]: ["not-json", "503"]}
        summary = predict_with_endpoint(server.url, "m", str(dataset_dir), "train", out, api_key_env="",
                                        concurrency=2, max_samples=6, progress=False, sleep=sleeps.append)
    assert summary["predicted"] == 6 and summary["failed"] == 0 and summary["retries"] == 5
    assert [r["id"] for r in _records(out)] == [r["id"] for r in rows]
    assert 0.0 in sleeps                               # the 429's Retry-After: 0 honoured
    assert all(s > 0 for s in sleeps if s != 0.0)      # the others back off
    tries = {d: sum(1 for q in server.requests if q["digest"] == d) for d in digests}
    assert tries[digests[0]] == 3 and tries[digests[2]] == 2 and tries[digests[3]] == 3 and tries[digests[1]] == 1
    assert all(q["auth"] is None for q in server.requests)     # no key variable: no Authorization header


def test_a_sample_that_keeps_failing_is_logged_skipped_and_asked_again_on_resume(dataset_dir, tmp_path):
    rows = _rows(dataset_dir)[:5]
    out = tmp_path / "preds.jsonl"
    with StubServer() as server:
        digests = [_digest_of_row(r) for r in rows]
        # Sample 1 times out on every try (1.5 s > 0.5 s); sample 3 gets a 400 (not retried).
        server.script = {digests[1]: ["slow"] * 3, digests[3]: ["400"]}
        summary = predict_with_endpoint(server.url, "m", str(dataset_dir), "train", out, api_key_env="",
                                        concurrency=3, max_samples=5, timeout_s=0.5, max_retries=2,
                                        progress=False, sleep=lambda s: None)
        assert summary["predicted"] == 3 and summary["failed"] == 2
        assert [r["id"] for r in _records(out)] == [rows[i]["id"] for i in (0, 2, 4)]
        failures = {f["id"]: f for f in _records(errors_path(out))}
        assert set(failures) == {rows[1]["id"], rows[3]["id"]}
        assert "within 0.5 s" in failures[rows[1]["id"]]["error"] and failures[rows[1]["id"]]["tries"] == 3
        assert failures[rows[3]["id"]]["status"] == 400 and failures[rows[3]["id"]]["tries"] == 1
        asked_before = len(server.requests)
        # The same command again: only the two missing samples are asked for, and the file is complete.
        again = predict_with_endpoint(server.url, "m", str(dataset_dir), "train", out, api_key_env="",
                                      concurrency=3, max_samples=5, timeout_s=0.5, max_retries=2, progress=False)
        assert again["predicted"] == 2 and again["already_done"] == 3 and again["failed"] == 0
        assert len(server.requests) - asked_before == 2
    assert sorted(r["id"] for r in _records(out)) == sorted(r["id"] for r in rows)


def test_a_refused_key_stops_the_run_with_one_line_and_writes_no_key(dataset_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DRIVEMRP_TEST_KEY", SECRET)
    out = tmp_path / "preds.jsonl"
    with StubServer(require_key="another-key") as server:
        code = cli_main(["predict", "--endpoint", server.url, "--model", "m", "--data", str(dataset_dir),
                         "--split", "train", "--out", str(out), "--api-key-env", "DRIVEMRP_TEST_KEY",
                         "--no-progress", "--max-samples", "8"])
        asked = len(server.requests)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "refused the key" in err[0] and "DRIVEMRP_TEST_KEY" in err[0] and SECRET not in err[0]
    assert asked <= 8 and not out.read_text()
    _no_secret_under(tmp_path)


def test_cli_exit_code_3_when_samples_fail_and_one_line_errors(dataset_dir, tmp_path, capsys):
    out = tmp_path / "preds.jsonl"
    rows = _rows(dataset_dir)[:3]
    with StubServer() as server:
        server.script = {_digest_of_row(rows[1]): ["400"]}
        code = cli_main(["predict", "--endpoint", server.url, "--model", "m", "--data", str(dataset_dir),
                         "--split", "train", "--out", str(out), "--no-progress", "--max-samples", "3",
                         "--api-key-env", ""])
    captured = capsys.readouterr()
    assert code == 3 and "1 sample(s) failed" in captured.out and len(_records(out)) == 2
    for argv, message in ((["--endpoint", "ftp://host/v1"], "expected an http:// or https:// URL"),
                          (["--endpoint", "http://127.0.0.1:9/v1", "--concurrency", "0"], "--concurrency 0"),
                          (["--endpoint", "http://127.0.0.1:9/v1", "--adapter", str(tmp_path)], "--adapter"),
                          (["--endpoint", ""], "expected an http:// or https:// URL"),   # not the local model
                          (["--endpoint", "http://u:pw@127.0.0.1:9/v1"], "credentials in the endpoint URL"),
                          (["--endpoint", "http://127.0.0.1:9/v1", "--cut-repeats"], "--cut-repeats")):
        code = cli_main(["predict", "--model", "m", "--data", str(dataset_dir), "--out", str(tmp_path / "x.jsonl"),
                         "--no-progress", *argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and message in err[0], (argv, err)


def test_an_unreachable_server_fails_each_sample_after_its_retries(dataset_dir, tmp_path):
    out = tmp_path / "preds.jsonl"
    summary = predict_with_endpoint("http://127.0.0.1:9/v1", "m", str(dataset_dir), "train", out, api_key_env="",
                                    max_samples=2, max_retries=1, timeout_s=2, progress=False, sleep=lambda s: None)
    assert summary["predicted"] == 0 and summary["failed"] == 2
    assert all("cannot reach" in f["error"] for f in _records(errors_path(out)))
