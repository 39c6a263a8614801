"""Real Argoverse 2 drives scored as they were driven (../shared/data/real/av2; skipped when absent).

The check is against the raw 200 Hz pose stream of each log, read here with pyarrow and differentiated by
local polynomial fits (numpy), not through the scene files or any helper of ours.
"""

import json

import numpy as np
import pytest

from tests.conftest import SHARED_DATA

AV2 = SHARED_DATA / "av2"
pytestmark = pytest.mark.skipif(not AV2.is_dir(), reason="../shared/data/real/av2 is absent")
POSE_LOGS = ["sensor_val_7fab2350", "sensor_adcf7d18", "scenario_mining_3b3570b4"]


@pytest.fixture(scope="module")
def logged_scores(tmp_path_factory):
    from drivemrp.render.score_job import score_candidates
    from drivemrp.sim.sources.av2.export import export_av2
    from drivemrp.sim.sources.export_config import SceneExportConfig

    root = tmp_path_factory.mktemp("av2")
    export_av2(AV2, root / "scenes", SceneExportConfig(), workers=1, progress=False)
    summary = score_candidates(root / "scenes", None, root / "logged.jsonl", logged=True, progress=False)
    lines = (root / "logged.jsonl").read_text().splitlines()
    return summary, [json.loads(line) for line in lines], root


def _raw_longitudinal_accel(folder, t0_ns: int):
    """(times after t0 (s), longitudinal acceleration (m/s2)) from the raw pose stream: speed from local line
    fits over 0.2 s, then its slope over 0.4 s windows."""
    import pyarrow.feather as feather

    table = feather.read_table(AV2 / folder / "city_SE3_egovehicle.feather")
    t = (np.asarray(table["timestamp_ns"]) - t0_ns) / 1e9
    x, y = np.asarray(table["tx_m"]), np.asarray(table["ty_m"])
    keep = (t > -0.6) & (t < 3.6)
    t, x, y = t[keep], x[keep], y[keep]
    grid = np.arange(-0.3, 3.31, 0.05)

    def slope(times, values, centre, half):
        near = np.abs(times - centre) <= half
        return np.polyfit(times[near] - centre, values[near], 1)[0]

    speed = np.array([np.hypot(slope(t, x, c, 0.1), slope(t, y, c, 0.1)) for c in grid])
    accel = np.array([slope(grid, speed, c, 0.2) for c in grid])
    return grid, accel


def _sustained(times, values, *, above=None, below=None, duration_s=0.5):
    over = (values > above) if above is not None else (values < below)
    inside = (times > 0) & (times <= 3.0)
    run, best, step = 0, 0, float(times[1] - times[0])
    for flag in over & inside:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best * step >= duration_s - 1e-9


def test_every_real_anchor_is_scored_without_collisions_or_off_road(logged_scores):
    summary, records, _ = logged_scores
    assert len(records) == 39 and not summary.errors and not summary.skipped_scenes
    assert all(r["feasible"] for r in records), [r["infeasible_reasons"] for r in records if not r["feasible"]]
    assert not any(r["labels"]["collision"] for r in records)
    assert not any(r["rules"]["drivable"]["departed"] for r in records)
    assert all(r["horizon_complete"] for r in records)


def test_real_acceleration_flags_are_what_the_raw_pose_stream_shows(logged_scores):
    """Every abnormal acceleration / deceleration verdict equals the raw stream's, away from the thresholds
    (within 0.3 m/s2 of one, both smoothings may differ)."""
    _, records, _ = logged_scores
    checked = 0
    for record in records:
        scene = record["scene_id"]
        folder = next((f for f in POSE_LOGS if f.split("_")[-1] in scene), None)
        if folder is None:
            continue   # the forecasting scenario has no raw pose stream (a 10 Hz table)
        t0_ns = int(record["scene_id"].rsplit("-", 1)[-1])
        times, accel = _raw_longitudinal_accel(folder, t0_ns)
        future = (times > 0) & (times <= 3.0)
        for flag, kwargs, threshold in (("abnormal_acceleration", {"above": 2.4}, 2.4),
                                        ("abnormal_deceleration", {"below": -4.05}, -4.05)):
            raw = _sustained(times, accel, **kwargs)
            peak = accel[future].max() if threshold > 0 else accel[future].min()
            if abs(peak - threshold) < 0.3:
                continue
            assert record["labels"][flag] == raw, (scene, flag, round(float(peak), 2))
            checked += 1
    assert checked >= 40


def test_the_reader_t0_acceleration_matches_the_raw_stream(logged_scores):
    """The exporter's t0 acceleration (a local fit, not a +-0.05 s second difference, which was off by 2 m/s2
    on average and up to 10) within 0.5 m/s2 of the raw stream's at every anchor."""
    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard

    _, _, root = logged_scores
    errors = []
    for path in list_scene_files(root / "scenes"):
        shard = read_scene_shard(path)
        for index, meta in enumerate(shard.metas):
            folder = next((f for f in POSE_LOGS if f.split("_")[-1] in meta.scene_id), None)
            if folder is None:
                continue
            scene, _ = shard.scene(index)
            times, accel = _raw_longitudinal_accel(folder, int(meta.scene_id.rsplit("-", 1)[-1]))
            errors.append(abs(float(scene.ego.ax_mps2[-1]) - float(np.interp(0.0, times, accel))))
    assert len(errors) >= 30 and max(errors) < 0.5, (len(errors), max(errors))
