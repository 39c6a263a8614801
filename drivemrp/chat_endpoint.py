"""One client for OpenAI-compatible chat-completions servers (vLLM, SGLang, LMDeploy, TGI, hosted APIs).

``POST {base_url}/chat/completions`` with a JSON body, the API key (read from an environment variable
by the caller, never taken from the command line) as a bearer token, a timeout per call, and a retry
policy for what is worth retrying: 429 and 5xx (honouring ``Retry-After``), a timeout, a refused or
reset connection, and an answer that is not a chat completion. Any other 4xx is the request's own
fault and is not retried; 401 / 403 mean the key is wrong for every request.

Redirects are never followed: urllib's default would send the key to wherever a 3xx points and turn the
POST into a bodiless GET, whose answer would then be saved as a prediction. A redirect is an error for that
sample naming where it pointed. ``timeout_s`` bounds each socket read and the whole answer body (a server
trickling bytes cannot hold a request longer), and a torn or garbled HTTP answer is retried like a dropped
connection.

Stdlib only (``urllib``): the callers run it from threads, one request per thread.
"""

from __future__ import annotations

import http.client
import json
import random
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass

# Retry-After beyond this is capped: a server asking for minutes should be retried, not waited out blindly.
MAX_RETRY_AFTER_S = 30.0
# A chat completion is kilobytes; an answer beyond this is not one and is not read into memory.
MAX_ANSWER_BYTES = 64 * 1024 * 1024


class _RefuseRedirects(urllib.request.HTTPRedirectHandler):
    """No 3xx is followed: urllib then raises the 3xx as an HTTPError, which ``post`` reports."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        return None


_OPENER = urllib.request.build_opener(_RefuseRedirects)


class EndpointError(Exception):
    """A request that failed; ``retryable`` says whether asking again may help, ``status`` the HTTP code."""

    def __init__(self, message: str, *, retryable: bool, status: int | None = None, retry_after_s: float | None = None):
        super().__init__(message)
        self.retryable = retryable
        self.status = status
        self.retry_after_s = retry_after_s


class EndpointAuthError(EndpointError):
    """401 / 403: the key (or its absence) is refused; no request will succeed."""


def _read_body(response, deadline: float) -> bytes:
    """The whole body, one socket read at a time, raising TimeoutError past ``deadline`` (monotonic s)."""
    chunks, size = [], 0
    while True:
        if time.monotonic() > deadline:
            raise TimeoutError
        chunk = response.read1(65536)
        if not chunk:
            return b"".join(chunks)
        size += len(chunk)
        if size > MAX_ANSWER_BYTES:
            raise EndpointError(f"the answer is over {MAX_ANSWER_BYTES // 2**20} MiB; not a chat completion",
                                retryable=False)
        chunks.append(chunk)


def chat_completions_url(base_url: str) -> str:
    """``http://host:8000/v1`` -> ``.../v1/chat/completions``; a URL already ending so is kept."""
    url = base_url.rstrip("/")
    if not url.startswith(("http://", "https://")):
        raise ValueError(f"{base_url!r}: expected an http:// or https:// URL of an OpenAI-compatible server "
                         f"(e.g. http://127.0.0.1:8000/v1)")
    if "@" in urllib.parse.urlsplit(url).netloc:
        # The URL is written to run.json and every error line; a password in it would be too.
        raise ValueError("credentials in the endpoint URL (user:password@host) are not supported: they would be "
                         "written to the run record; pass the key through --api-key-env")
    return url if url.endswith("/chat/completions") else url + "/chat/completions"


def _retry_after(headers) -> float | None:
    value = headers.get("Retry-After") if headers is not None else None
    try:
        return min(max(float(value), 0.0), MAX_RETRY_AFTER_S) if value is not None else None
    except ValueError:   # an HTTP date: not worth parsing, the backoff applies
        return None


def answer_text(answer) -> str:
    """The first choice's message content of a chat completion; EndpointError (retryable) when malformed."""
    try:
        content = answer["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise EndpointError("the answer is not a chat completion (no choices[0].message.content)",
                            retryable=True) from None
    if isinstance(content, list):   # some servers answer with content parts
        content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
    if not isinstance(content, str):
        raise EndpointError(f"choices[0].message.content is {type(content).__name__}, not text", retryable=True)
    return content


@dataclass(frozen=True)
class ChatEndpoint:
    base_url: str
    api_key: str = ""
    timeout_s: float = 60.0

    @property
    def url(self) -> str:
        return chat_completions_url(self.base_url)

    def post(self, body: dict) -> dict:
        """One request; the decoded JSON answer, or EndpointError."""
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        request = urllib.request.Request(self.url, data=json.dumps(body).encode("utf-8"), headers=headers,
                                         method="POST")
        deadline = time.monotonic() + self.timeout_s
        try:
            with _OPENER.open(request, timeout=self.timeout_s) as response:  # noqa: S310 (user's URL)
                raw = _read_body(response, deadline)
        except urllib.error.HTTPError as exc:
            status = exc.code
            if 300 <= status < 400:
                raise EndpointError(f"HTTP {status} from {self.url}: redirected to {exc.headers.get('Location')!r}; "
                                    f"redirects are not followed (the key would go with them): pass the final "
                                    f"URL as --endpoint", retryable=False, status=status) from None
            detail = exc.read(300).decode("utf-8", "replace").strip().replace("\n", " ")
            message = f"HTTP {status} from {self.url}" + (f": {detail}" if detail else "")
            if status in (401, 403):
                raise EndpointAuthError(message, retryable=False, status=status) from None
            raise EndpointError(message, retryable=status == 429 or status >= 500, status=status,
                                retry_after_s=_retry_after(exc.headers)) from None
        except (TimeoutError, socket.timeout):
            raise EndpointError(f"no answer from {self.url} within {self.timeout_s:g} s", retryable=True) from None
        except http.client.HTTPException as exc:   # IncompleteRead, BadStatusLine, ...: a torn answer
            raise EndpointError(f"a broken HTTP answer from {self.url} ({type(exc).__name__})",
                                retryable=True) from None
        except (urllib.error.URLError, ConnectionError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            if isinstance(reason, (TimeoutError, socket.timeout)):
                raise EndpointError(f"no answer from {self.url} within {self.timeout_s:g} s",
                                    retryable=True) from None
            raise EndpointError(f"cannot reach {self.url} ({reason})", retryable=True) from None
        try:
            return json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            raise EndpointError(f"the answer from {self.url} is not JSON ({raw[:80]!r})", retryable=True) from None

    def complete(self, body: dict) -> str:
        """The answer's text (one request, no retries)."""
        return answer_text(self.post(body))


def backoff_s(attempt: int, *, base_s: float = 0.5, cap_s: float = 20.0, rng: random.Random | None = None) -> float:
    """Exponential backoff with full jitter for retry ``attempt`` (0 = the first retry)."""
    ceiling = min(cap_s, base_s * 2 ** attempt)
    return (rng or random).uniform(0.5 * ceiling, ceiling)


def complete_with_retries(endpoint: ChatEndpoint, body: dict, *, max_retries: int, on_retry=None,
                          sleep=time.sleep, base_backoff_s: float = 0.5) -> str:
    """``endpoint.complete(body)``, asked again up to ``max_retries`` times while the failure is retryable
    (waiting ``Retry-After`` where the server says, else the jittered backoff). ``on_retry(attempt, error)``
    hears of every failed try that is retried. Raises the last EndpointError."""
    for attempt in range(max_retries + 1):
        try:
            return endpoint.complete(body)
        except EndpointError as error:
            if not error.retryable or attempt == max_retries:
                raise
            if on_retry is not None:
                on_retry(attempt, error)
            sleep(error.retry_after_s if error.retry_after_s is not None
                  else backoff_s(attempt, base_s=base_backoff_s))
    raise AssertionError("unreachable")
