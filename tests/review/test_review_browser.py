"""The review page in a real browser: headless Chromium (Debian's package) driven by Playwright.

Ten samples reviewed by keyboard (one rejected, one relabelled, eight accepted); the export reflects
it. A screenshot goes to ``test-artifacts/review-page.png``. Without Chromium the test skips, saying so,
unless ``DRIVEMRP_REQUIRE_BROWSER=1`` (CI sets it: there a missing browser is a failure).
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from tests.review.conftest import open_session

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path:
        return path
    message = "no Chromium found (Debian: apt-get install chromium); the review page's browser test needs it"
    if os.environ.get("DRIVEMRP_REQUIRE_BROWSER") == "1" or os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture
def served(dataset):
    import uvicorn

    from drivemrp.review.review_bench import _free_port
    from drivemrp.review.web_app import create_app

    session = open_session(dataset, "double_review_share=0.0")
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(create_app(session), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    # Wait for the server as long as it takes (no clock: a busy machine is slow, not wrong); a server that fails
    # to start ends its thread, which ends the wait.
    while not server.started and thread.is_alive():
        time.sleep(0.05)
    assert server.started, "the review server did not start (its thread ended)"
    yield session, f"http://127.0.0.1:{port}/"
    server.should_exit = True
    thread.join(timeout=10)
    session.close()


def test_ten_samples_reviewed_by_keyboard_in_chromium(served, tmp_path):
    executable = _chromium()
    sync_api = pytest.importorskip("playwright.sync_api")
    from drivemrp.eval.dataset_split import read_split
    from drivemrp.review.reviewed_export import export_reviewed

    session, url = served
    labels = ["no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration", "illegal_lane_change"]
    expected = {}
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(url)
        page.fill("#reviewer", "alice")
        page.press("#reviewer", "Enter")        # leaves the field (change event): the first sample loads
        page.wait_for_function("document.querySelector('#sample').dataset.sampleId !== ''")
        for step in range(10):
            sample_id = page.get_attribute("#sample", "data-sample-id")
            machine = page.text_content("#label")
            page.wait_for_function("document.querySelector('#img-bev').naturalWidth > 0")
            if step == 0:
                ARTIFACTS.mkdir(exist_ok=True)
                page.screenshot(path=str(ARTIFACTS / "review-page.png"), full_page=True)
            if step == 3:
                page.keyboard.press("r")
                page.wait_for_selector("#reject-panel:not([hidden])")
                page.keyboard.press("2")                    # the second listed reason
                expected[sample_id] = ("reject", session.config.reject_reasons[1])
            elif step == 6:
                target = next(label for label in labels if label != machine)
                page.keyboard.press(str(labels.index(target) + 1))
                expected[sample_id] = ("relabel", target)
            else:
                page.keyboard.press("a")
                expected[sample_id] = ("accept", machine)
            page.wait_for_function(f"document.querySelector('#sample').dataset.sampleId !== '{sample_id}'")
        status = page.text_content("#status")
        assert not errors, errors
        browser.close()
    assert "accept" in status
    events = session.store.events()
    assert len(events) == 10
    decided = {event.sample_id: event for event in events}
    assert set(decided) == set(expected)
    for sample_id, (decision, value) in expected.items():
        assert decided[sample_id].decision == decision
        if decision == "reject":
            assert decided[sample_id].reason == value
        if decision == "relabel":
            assert decided[sample_id].label == value
    out = tmp_path / "reviewed"
    export_reviewed(session, out)
    kept = {s.sample_id: s for split in ("train", "val", "test") for s in read_split(out, split)}
    rejected = [s for s, (d, _) in expected.items() if d == "reject"]
    relabelled = [(s, v) for s, (d, v) in expected.items() if d == "relabel"]
    assert rejected[0] not in kept and len(kept) == len(session.index) - 1
    assert kept[relabelled[0][0]].label == relabelled[0][1]
