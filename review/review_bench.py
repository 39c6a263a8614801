"""``drivemrp bench review``: the review API's latency over HTTP and the queue's build time.

API: a dataset of ``samples`` samples (``--data``, or a small synthesized dataset cloned to that size:
each clone a new id with its pictures hard-linked and its rule values shifted, so the doubt queue has
work) is served by uvicorn on loopback, as ``review serve`` does; one client times ``GET next`` +
``GET sample`` (what the page waits for between two samples) and ``POST decision``, beside the floor of
the same server and client (``GET /api/health``) in the same run. The review state goes to a temporary
``review.sqlite``, never to the dataset's.

Queue: the doubt-first queue over 100,000 samples (random rule values around the thresholds) built by
:func:`build_queue_order`, against a plain Python loop computing the same doubt order.
"""

from __future__ import annotations

import json
import random
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from drivemrp.dataset_format import (CAPTION_FILE, SPLITS, TRAJECTORY_FILE, iter_jsonl_records, record_json_text,
                                     split_index_path)
from drivemrp.errors import DriveMRPError
from drivemrp.machine import describe_machine, print_bench_report

TARGET_NEXT_P95_MS = 50.0
TARGET_DECISION_P95_MS = 20.0
TARGET_QUEUE_S = 2.0
QUEUE_SAMPLES = 100_000


def _synthesized(folder: Path, num_samples: int) -> Path:
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    config = load_config(SynthConfig, None, [f"dataset.num_samples={num_samples}", "dataset.work_units=2",
                                             "dataset.scenes_per_batch=8", "workers=2"])
    run_synth(config, folder, ProceduralSource(config.procedural, config.seed), progress=False)
    return folder


def clone_dataset(base: Path, out: Path, num_samples: int, seed: int = 0) -> Path:
    """``out``: ``num_samples`` samples cloned from ``base`` (ids ``<id>--r<n>``, pictures hard-linked, rule
    values shifted by up to +-0.5 so that some land near the thresholds)."""
    rng = random.Random(seed)
    out.mkdir(parents=True)
    shutil.copy2(base / "metadata.json", out / "metadata.json")
    base_records = [(split, record) for split in SPLITS if split_index_path(base, split).is_file()
                    for _, record in iter_jsonl_records(split_index_path(base, split))]
    per_split = {split: [] for split in SPLITS}
    for n in range(num_samples):
        split, record = base_records[n % len(base_records)]
        sample_id = f"{record['id']}--r{n:06d}"
        source, target = base / split / record["id"], out / split / sample_id
        target.mkdir(parents=True)
        for item in source.iterdir():
            if item.name not in (TRAJECTORY_FILE, CAPTION_FILE):
                try:
                    (target / item.name).hardlink_to(item)
                except OSError:
                    shutil.copy2(item, target / item.name)
        trajectory = json.loads((source / TRAJECTORY_FILE).read_text(encoding="utf-8"))
        trajectory["id"] = sample_id
        for group, key in (("collision", "min_distance_m"), ("longitudinal", "peak_accel_mps2"),
                           ("longitudinal", "peak_decel_mps2"), ("drivable", "max_departure_m")):
            value = (trajectory.get("rules") or {}).get(group, {}).get(key)
            if isinstance(value, (int, float)):
                trajectory["rules"][group][key] = round(max(0.0, value + rng.uniform(-0.5, 0.5)) if key in (
                    "min_distance_m", "max_departure_m") else value + rng.uniform(-0.5, 0.5), 3)
        (target / TRAJECTORY_FILE).write_text(record_json_text(trajectory), encoding="utf-8")
        shutil.copy2(source / CAPTION_FILE, target / CAPTION_FILE)
        images = [path.replace(f"/{record['id']}/", f"/{sample_id}/") for path in record.get("images", [])]
        per_split[split].append({**record, "id": sample_id, "images": images})
    for split, records in per_split.items():
        split_index_path(out, split).write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in records),
                                                encoding="utf-8")
    return out


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _percentiles_ms(seconds: list[float]) -> dict:
    values = np.asarray(seconds) * 1000.0
    return {"p50_ms": round(float(np.percentile(values, 50)), 2), "p95_ms": round(float(np.percentile(values, 95)), 2),
            "max_ms": round(float(values.max()), 2), "n": int(values.size)}


WARM_UP_REQUESTS = 20


def time_api(data_dir: Path, db_path: Path, requests: int) -> dict:
    import httpx
    import uvicorn

    from drivemrp.review.session import ReviewSession
    from drivemrp.review.web_app import create_app

    start = time.perf_counter()
    session = ReviewSession(data_dir, db_path=db_path)
    index_s = time.perf_counter() - start
    # Each request decides one sample (no double review here): a dataset smaller than the warm-up plus the
    # requests would run out of samples, so the requests are cut to what it holds.
    requests = min(requests, len(session.index) - WARM_UP_REQUESTS)
    if requests < 1:
        session.close()
        raise DriveMRPError(f"{data_dir}: {len(session.index)} samples; the review bench needs at least "
                            f"{WARM_UP_REQUESTS + 1} (--samples)")
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(create_app(session), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    labels = ["no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration", "illegal_lane_change"]
    floor, next_and_sample, decisions = [], [], []
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as client:
            for n in range(requests + WARM_UP_REQUESTS):       # the first ones warm up, not timed
                t0 = time.perf_counter()
                client.get("/api/health").raise_for_status()
                t1 = time.perf_counter()
                sample_id = client.get("/api/queue/next", params={"reviewer": "bench"}).json()["id"]
                sample = client.get(f"/api/samples/{sample_id}").json()
                t2 = time.perf_counter()
                body = {"reviewer": "bench", "decision": "accept", "fingerprint": sample["fingerprint"]}
                if n % 5 == 1:
                    body = {**body, "decision": "relabel",
                            "label": next(label for label in labels if label != sample["label"])}
                if n % 5 == 3:
                    body = {**body, "decision": "reject", "reason": "picture unreadable"}
                client.post(f"/api/samples/{sample_id}/decisions", json=body).raise_for_status()
                t3 = time.perf_counter()
                if n >= WARM_UP_REQUESTS:
                    floor.append(t1 - t0)
                    next_and_sample.append(t2 - t1)
                    decisions.append(t3 - t2)
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        session.close()
    return {"samples": len(session.index), "index_build_s": round(index_s, 2), "floor": _percentiles_ms(floor),
            "next_and_sample": _percentiles_ms(next_and_sample), "decision": _percentiles_ms(decisions)}


def random_index(num_samples: int, seed: int = 0):
    from drivemrp.review.sample_index import SampleIndex

    rng = np.random.default_rng(seed)
    labels = np.array(["no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration",
                       "illegal_lane_change"], dtype=object)
    crossed = rng.random(num_samples) < 0.2
    return SampleIndex(
        ids=[f"s{n:07d}" for n in range(num_samples)], split=np.array(["train"] * num_samples, dtype=object),
        label=labels[rng.integers(0, 5, num_samples)],
        source=np.array(["procedural", "nuplan", "av2"], dtype=object)[rng.integers(0, 3, num_samples)],
        fingerprint=["0"] * num_samples,
        values={"min_distance_m": rng.uniform(0, 10, num_samples), "peak_accel_mps2": rng.uniform(0, 4, num_samples),
                "accel_over_s": rng.uniform(0, 2, num_samples), "peak_decel_mps2": rng.uniform(-7, 0, num_samples),
                "decel_over_s": rng.uniform(0, 2, num_samples), "max_departure_m": rng.uniform(0, 1, num_samples),
                "first_cross_time_s": np.where(crossed, rng.uniform(0.1, 3.0, num_samples), np.nan)},
        horizon_s=3.0, thresholds={"collision_margin_m": 0.3, "max_longitudinal_accel_mps2": 2.4,
                                   "min_longitudinal_accel_mps2": -4.05, "accel_min_duration_s": 0.5,
                                   "drivable_tolerance_m": 0.3})


def python_doubt_order(index, config) -> list[int]:
    """The baseline: the same doubt order, one sample at a time in plain Python."""
    thresholds, bands = index.thresholds, config.doubt
    scored = []
    for position in range(len(index)):
        v = {name: float(values[position]) for name, values in index.values.items()}
        candidates = [(v["min_distance_m"], thresholds["collision_margin_m"], bands.collision_distance_m),
                      (v["peak_accel_mps2"], thresholds["max_longitudinal_accel_mps2"], bands.acceleration_mps2),
                      (v["peak_decel_mps2"], thresholds["min_longitudinal_accel_mps2"], bands.acceleration_mps2),
                      (v["accel_over_s"] if v["peak_accel_mps2"] > thresholds["max_longitudinal_accel_mps2"]
                       else float("nan"), thresholds["accel_min_duration_s"], bands.sustained_s),
                      (v["decel_over_s"] if v["peak_decel_mps2"] < thresholds["min_longitudinal_accel_mps2"]
                       else float("nan"), thresholds["accel_min_duration_s"], bands.sustained_s),
                      (v["max_departure_m"], thresholds["drivable_tolerance_m"], bands.drivable_departure_m),
                      (index.horizon_s - v["first_cross_time_s"], 0.0, bands.late_line_crossing_s)]
        closest = min((abs(value - threshold) / band for value, threshold, band in candidates
                       if value == value and abs(value - threshold) <= band), default=None)
        if closest is not None:
            scored.append((closest, position))
    return [position for _, position in sorted(scored)]


def time_queue(num_samples: int, repeats: int) -> dict:
    from drivemrp.review.queue_order import build_queue_order
    from drivemrp.review.review_config import ReviewConfig

    index, config = random_index(num_samples), ReviewConfig()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        order = build_queue_order(index, config)
        best = min(best, time.perf_counter() - start)
    start = time.perf_counter()
    baseline = python_doubt_order(index, config)
    baseline_s = time.perf_counter() - start
    same = list(order.order[:order.num_doubt]) == baseline
    return {"samples": num_samples, "build_s": round(best, 4), "python_baseline_s": round(baseline_s, 3),
            "speedup": round(baseline_s / best, 1), "in_doubt": order.num_doubt, "same_doubt_order": same}


def run_review_bench(*, samples: int, data: Path | None, quick: bool, as_json: bool) -> int:
    requests = 60 if quick else 400
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-review-") as tmp:
        tmp = Path(tmp)
        if data is None:
            base = _synthesized(tmp / "base", 20 if quick else 50)
            data = clone_dataset(base, tmp / "dataset", samples)
        api = time_api(Path(data), tmp / "review.sqlite", requests)
    queue = time_queue(QUEUE_SAMPLES, 2 if quick else 5)
    result = {"benchmark": "review", "machine": describe_machine(), "api": api, "queue": queue,
              "targets": {"next_and_sample_p95_ms": TARGET_NEXT_P95_MS, "decision_p95_ms": TARGET_DECISION_P95_MS,
                          "queue_100k_s": TARGET_QUEUE_S}}
    nxt, dec, floor = api["next_and_sample"], api["decision"], api["floor"]
    lines = [f"dataset: {api['samples']} samples (index built in {api['index_build_s']} s); {nxt['n']} requests each",
             f"GET next + GET sample : p50 {nxt['p50_ms']:.2f} ms, p95 {nxt['p95_ms']:.2f} ms "
             f"(target <= {TARGET_NEXT_P95_MS:.0f}; {TARGET_NEXT_P95_MS / nxt['p95_ms']:.1f}x under it)",
             f"POST decision         : p50 {dec['p50_ms']:.2f} ms, p95 {dec['p95_ms']:.2f} ms "
             f"(target <= {TARGET_DECISION_P95_MS:.0f}; {TARGET_DECISION_P95_MS / dec['p95_ms']:.1f}x under it)",
             f"server floor (GET /api/health): p50 {floor['p50_ms']:.2f} ms, p95 {floor['p95_ms']:.2f} ms",
             f"queue for {queue['samples']:,} samples: {queue['build_s']:.3f} s (target <= {TARGET_QUEUE_S:.0f} s; "
             f"plain Python {queue['python_baseline_s']:.2f} s = {queue['speedup']}x slower; "
             f"{queue['in_doubt']} in doubt; same doubt order: {queue['same_doubt_order']})"]
    return print_bench_report(result, lines, as_json=as_json)
