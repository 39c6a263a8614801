"""The chat-endpoint client against servers that misbehave on the wire (all on 127.0.0.1): a redirect is a
per-sample error and the key goes nowhere else, a torn or garbled answer is retryable, a body trickled byte by
byte is cut at the request's deadline, credentials in the URL are refused."""

from __future__ import annotations

import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from drivemrp.chat_endpoint import ChatEndpoint, EndpointError, chat_completions_url

SECRET = "sk-wire-test-key"
ANSWER = json.dumps({"choices": [{"message": {"content": "Risk: no risk."}}]}).encode()


def _serve(handler_class):
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler_class)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


@pytest.fixture
def other_host():
    """Where a redirect points: it records every request it gets."""
    seen: list[dict] = []

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def _answer(self):
            seen.append({"method": self.command, "auth": self.headers.get("Authorization")})
            self.send_response(200)
            self.send_header("Content-Length", str(len(ANSWER)))
            self.end_headers()
            self.wfile.write(ANSWER)

        do_GET = do_POST = _answer

    server = _serve(Handler)
    yield f"http://127.0.0.1:{server.server_address[1]}", seen
    server.shutdown()


@pytest.mark.parametrize("status", [301, 302, 303, 307, 308])
def test_a_redirect_is_an_error_and_the_key_goes_nowhere_else(other_host, status):
    target, seen = other_host

    class Redirecting(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):
            self.rfile.read(int(self.headers["Content-Length"]))
            self.send_response(status)
            self.send_header("Location", f"{target}/v1/chat/completions")
            self.send_header("Content-Length", "0")
            self.end_headers()

    server = _serve(Redirecting)
    try:
        endpoint = ChatEndpoint(f"http://127.0.0.1:{server.server_address[1]}/v1", api_key=SECRET, timeout_s=60)
        with pytest.raises(EndpointError, match="redirects are not followed") as caught:
            endpoint.complete({"model": "m", "messages": []})
        assert caught.value.status == status and not caught.value.retryable
        assert target in str(caught.value) and SECRET not in str(caught.value)
        assert seen == []
    finally:
        server.shutdown()


def _raw_server(reply):
    """A TCP server that reads the request head and calls ``reply(connection)``."""
    listener = socket.create_server(("127.0.0.1", 0))

    def loop():
        while True:
            try:
                connection, _ = listener.accept()
            except OSError:
                return
            with connection:
                connection.recv(65536)
                try:
                    reply(connection)
                except OSError:
                    pass

    threading.Thread(target=loop, daemon=True).start()
    return listener, f"http://127.0.0.1:{listener.getsockname()[1]}/v1"


@pytest.mark.parametrize("reply", [
    lambda c: c.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 500\r\n\r\n{\"choices\""),   # IncompleteRead
    lambda c: c.sendall(b"this is not HTTP\r\n\r\n"),                                     # BadStatusLine
    lambda c: c.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: abc\r\n\r\n{}"),             # bad length
], ids=["incomplete-read", "bad-status-line", "bad-content-length"])
def test_a_torn_or_garbled_answer_is_a_retryable_error(reply):
    listener, url = _raw_server(reply)
    try:
        with pytest.raises(EndpointError) as caught:
            ChatEndpoint(url, timeout_s=60).complete({"model": "m", "messages": []})
        assert caught.value.retryable
    finally:
        listener.close()


def test_a_trickled_body_is_cut_at_the_deadline():
    def trickle(connection):
        connection.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n"
                           + f"Content-Length: {len(ANSWER)}\r\n\r\n".encode())
        for byte in ANSWER:            # one byte every 0.2 s: each read is quick, the whole is not
            connection.sendall(bytes([byte]))
            time.sleep(0.2)

    listener, url = _raw_server(trickle)
    try:
        with pytest.raises(EndpointError, match="no answer .* within 1 s") as caught:
            ChatEndpoint(url, timeout_s=1).complete({"model": "m", "messages": []})
        assert caught.value.retryable
    finally:
        listener.close()


def test_credentials_in_the_url_are_refused():
    with pytest.raises(ValueError, match="credentials in the endpoint URL"):
        chat_completions_url("http://user:hunter2@127.0.0.1:8000/v1")
    assert chat_completions_url("http://127.0.0.1:8000/v1") == "http://127.0.0.1:8000/v1/chat/completions"
