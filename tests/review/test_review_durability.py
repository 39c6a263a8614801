"""Every acknowledged decision survives ``kill -9`` of the server (a real process, real HTTP)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from tests.review.conftest import open_session

httpx = pytest.importorskip("httpx")


def test_kill_9_during_a_stream_of_decisions_loses_none_that_were_acknowledged(dataset):
    from drivemrp.review.review_bench import _free_port
    from drivemrp.review.store import ReviewStore

    port = _free_port()
    server = subprocess.Popen([sys.executable, "-m", "drivemrp.cli", "review", "serve", str(dataset), "--port",
                               str(port), "--set", "double_review_share=1.0"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    base = f"http://127.0.0.1:{port}"
    # Waits for the server to answer, however busy the machine, and fails only when its process has ended.
    while server.poll() is None:
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.1)
    else:
        pytest.fail(f"the server did not start: {server.stdout.read().decode()}")
    session = open_session(dataset)                    # only to know the ids; closed before the stream
    ids = list(session.index.ids)
    session.close()
    acknowledged, lock = [], threading.Lock()

    def stream(reviewer):
        with httpx.Client(base_url=base, timeout=5) as client:
            for round_ in range(100):
                sample_id = ids[round_ % len(ids)]
                decision = {"reviewer": reviewer, "decision": "reject" if round_ % 3 else "accept",
                            "reason": f"r{round_}" if round_ % 3 else None}
                try:
                    response = client.post(f"/api/samples/{sample_id}/decisions", json=decision)
                except httpx.HTTPError:
                    return                              # the server is gone
                if response.status_code == 200:
                    with lock:
                        acknowledged.append((response.json()["event_id"], sample_id, reviewer))

    threads = [threading.Thread(target=stream, args=(name,)) for name in ("k1", "k2")]
    for thread in threads:
        thread.start()
    while len(acknowledged) < 20 and any(t.is_alive() for t in threads):
        time.sleep(0.005)
    os.kill(server.pid, signal.SIGKILL)
    for thread in threads:
        thread.join()
    server.wait()
    assert len(acknowledged) >= 20
    store = ReviewStore(dataset / "review.sqlite")
    logged = {event.event_id: (event.sample_id, event.reviewer) for event in store.events()}
    store.close()
    missing = [a for a in acknowledged if logged.get(a[0]) != (a[1], a[2])]
    assert not missing, f"{len(missing)} acknowledged decisions lost: {missing[:5]}"
