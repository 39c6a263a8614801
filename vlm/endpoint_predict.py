"""``drivemrp predict --endpoint URL --model NAME``: any served VLM as a baseline, into the same predictions file.

Each sample of the split goes to an OpenAI-compatible chat-completions server as one user message: the
images the local predictor would feed (BEV, front view; as ``data:image/png;base64`` URLs) followed by
the dataset's prompt, greedy (temperature 0). Requests run ``concurrency`` at a time; the answers are
written in split order (a finished answer waits for the ones before it), one JSON line each, flushed per
answer, so a killed run resumes where its file ends, like local predict. 429 and 5xx answers, timeouts,
dropped connections and malformed answers are asked again with backoff (``Retry-After`` honoured); a
sample that still fails is written to ``<out>.errors.jsonl`` (id, error, tries) and not to the
predictions, so the next run asks for it again. A refused key (401 / 403) stops the run at once.

The API key is read from the environment variable ``api_key_env`` and sent only as the bearer token:
it is never written to the predictions, the run record, the error log or the log.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path

from drivemrp.atomic_io import ensure_writable_dir
from drivemrp.chat_endpoint import (ChatEndpoint, EndpointAuthError, EndpointError, chat_completions_url,
                                    complete_with_retries)
from drivemrp.config import config_to_dict
from drivemrp.dataset_format import split_index_path
from drivemrp.errors import DriveMRPError
from drivemrp.run_contract import claim_run, files_digest
from drivemrp.vlm.inputs import InputConfig, read_split_rows
from drivemrp.vlm.predict import _done_ids, run_record_path

log = logging.getLogger(__name__)


def errors_path(out_path: Path) -> Path:
    """``preds.jsonl`` -> ``preds.jsonl.errors.jsonl``: the samples that failed, one line each."""
    return out_path.with_name(out_path.name + ".errors.jsonl")


def image_data_url(path: str | Path) -> str:
    """A PNG (or JPEG) file as a ``data:`` URL."""
    data = Path(path).read_bytes()
    kind = "jpeg" if data[:3] == b"\xff\xd8\xff" else "png"
    return f"data:image/{kind};base64," + base64.b64encode(data).decode("ascii")


def request_body(row: dict, model: str, *, max_tokens: int) -> dict:
    """The chat-completions body of one prompt row: its images in order, then its prompt text."""
    (user,) = [m for m in row["messages"] if m["role"] == "user"]
    images = iter(row["images"])
    content = []
    for item in user["content"]:
        if item["type"] == "image":
            content.append({"type": "image_url", "image_url": {"url": image_data_url(next(images))}})
        else:
            content.append({"type": "text", "text": item["text"]})
    return {"model": model, "messages": [{"role": "user", "content": content}], "temperature": 0.0,
            "max_tokens": max_tokens}


def endpoint_fingerprint(url: str, model: str, data_dir: str, split: str, inputs: InputConfig,
                         max_tokens: int) -> dict:
    """What decides an endpoint predictions file (the key, the concurrency and the timeouts stay out)."""
    return {"endpoint": url, "model": model, "split": split,
            "split_file": files_digest([split_index_path(data_dir, split)]), "inputs": config_to_dict(inputs),
            "max_new_tokens": max_tokens, "decoding": "greedy (temperature 0)"}


class _InOrderWriter:
    """Writes answers in split order: an answer waits until every row before it is written or failed."""

    def __init__(self, handle, order: list[str]):
        self.handle, self.order, self.next_index = handle, order, 0
        self.ready: dict[str, dict | None] = {}

    def put(self, sample_id: str, record: dict | None) -> int:
        """Store one outcome (None: failed); returns how many records were written now."""
        self.ready[sample_id] = record
        written = 0
        while self.next_index < len(self.order) and self.order[self.next_index] in self.ready:
            record = self.ready.pop(self.order[self.next_index])
            self.next_index += 1
            if record is not None:
                self.handle.write(json.dumps(record, ensure_ascii=False) + "\n")
                written += 1
        if written:
            self.handle.flush()
        return written


def _check_numbers(concurrency: int, timeout_s: float, max_retries: int, max_new_tokens: int) -> None:
    if concurrency < 1:
        raise DriveMRPError(f"--concurrency {concurrency}: expected an integer >= 1")
    if timeout_s <= 0:
        raise DriveMRPError(f"--timeout-s {timeout_s}: expected a positive number of seconds")
    if max_retries < 0:
        raise DriveMRPError(f"--max-retries {max_retries}: expected an integer >= 0")
    if max_new_tokens < 1:
        raise DriveMRPError(f"--max-new-tokens {max_new_tokens}: expected an integer >= 1")


def _ask_all(pool, ask, todo: list, concurrency: int, writer, error_log, bar, failures: list, stop, max_retries: int):
    """Every row asked on ``pool``, answers written in split order, failures logged; a refused key stops the
    run. Returns (answers written, the refusal or None)."""
    written, auth_error = 0, None
    pending: dict[Future, dict] = {}
    queue = iter(todo)
    # At most 2 x concurrency requests built at a time: the data URLs of a whole split stay off the heap.
    for row in queue:
        pending[pool.submit(ask, row)] = row
        if len(pending) >= 2 * concurrency:
            break
    while pending:
        finished, _ = wait(pending, return_when=FIRST_COMPLETED)
        for future in finished:
            row = pending.pop(future)
            try:
                record = future.result()
            except EndpointAuthError as exc:
                auth_error, record = exc, None
                stop.set()
            except EndpointError as exc:
                record = None
                if not stop.is_set():
                    failure = {"id": row["id"], "error": str(exc), "status": exc.status,
                               "tries": 1 + (max_retries if exc.retryable else 0)}
                    failures.append(failure)
                    error_log.write(json.dumps(failure, ensure_ascii=False) + "\n")
                    error_log.flush()
            written += writer.put(row["id"], record)
            bar.update(1)
            if not stop.is_set():
                for next_row in queue:
                    pending[pool.submit(ask, next_row)] = next_row
                    break
    return written, auth_error


def predict_with_endpoint(base_url: str, model: str, data_dir: str, split: str, out_path: str | Path, *,
                          inputs: InputConfig = InputConfig(), api_key_env: str = "OPENAI_API_KEY",
                          concurrency: int = 4, timeout_s: float = 120.0, max_retries: int = 5,
                          max_new_tokens: int = 256, max_samples: int | None = None, progress: bool = True,
                          sleep: Callable[[float], None] = time.sleep) -> dict:
    """Ask the server for every sample of the split not yet in ``out_path``; returns the counts."""
    _check_numbers(concurrency, timeout_s, max_retries, max_new_tokens)
    try:
        url = chat_completions_url(base_url)
    except ValueError as exc:
        raise DriveMRPError(f"--endpoint {exc}") from None
    api_key = os.environ.get(api_key_env, "") if api_key_env else ""
    rows = read_split_rows(data_dir, split, inputs, with_answer=False, max_samples=max_samples)
    out_path = Path(out_path)
    if out_path.is_dir():
        raise DriveMRPError(f"{out_path}: is a folder; --out names the predictions file (e.g. preds.jsonl)")
    ensure_writable_dir(out_path.parent, "predictions folder")
    if out_path.exists() and out_path.stat().st_size and not run_record_path(out_path).exists():
        raise DriveMRPError(f"{out_path}: predictions made without a run record (another tool or an older "
                            f"version); use another --out or remove it")
    claim_run(run_record_path(out_path), endpoint_fingerprint(url, model, data_dir, split, inputs, max_new_tokens),
              owner=out_path, what="endpoint, model or setting")
    done = _done_ids(out_path)
    todo = [row for row in rows if row["id"] not in done]
    endpoint = ChatEndpoint(base_url, api_key=api_key, timeout_s=timeout_s)
    failures: list[dict] = []
    retries = {"count": 0}
    lock = threading.Lock()
    stop = threading.Event()

    def ask(row: dict) -> dict:
        def count_retry(attempt: int, error: EndpointError) -> None:
            with lock:
                retries["count"] += 1
            log.info("%s: try %d failed (%s); asking again", row["id"], attempt + 1, error)

        if stop.is_set():
            raise EndpointError("not asked: the run was stopped", retryable=False)
        text = complete_with_retries(endpoint, request_body(row, model, max_tokens=max_new_tokens),
                                     max_retries=max_retries, on_retry=count_retry, sleep=sleep)
        return {"id": row["id"], "text": text.strip(), "model": model, "endpoint": url}

    from tqdm import tqdm

    start = time.perf_counter()
    with out_path.open("a", encoding="utf-8") as handle, \
            errors_path(out_path).open("a", encoding="utf-8") as error_log, \
            tqdm(total=len(todo), unit="sample", desc="predict (endpoint)", disable=not progress) as bar, \
            ThreadPoolExecutor(max_workers=concurrency, thread_name_prefix="endpoint") as pool:
        written, auth_error = _ask_all(pool, ask, todo, concurrency, _InOrderWriter(handle, [row["id"] for row in todo]),
                                       error_log, bar, failures, stop, max_retries)
    if errors_path(out_path).exists() and not errors_path(out_path).stat().st_size:
        errors_path(out_path).unlink()
    if auth_error is not None:
        raise DriveMRPError(f"{url}: the server refused the key ({auth_error}); set {api_key_env} to a valid "
                            f"key (it is read from the environment only)")
    seconds = time.perf_counter() - start
    return {"predicted": written, "failed": len(failures), "retries": retries["count"],
            "already_done": len(rows) - len(todo), "total": len(rows), "rank": 0, "processes": 1,
            "seconds": round(seconds, 2), "samples_per_s": round(written / seconds, 2) if seconds > 0 else 0.0,
            "out": str(out_path), "errors": str(errors_path(out_path)) if failures else None}
