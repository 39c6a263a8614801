"""Real Argoverse 2 drives scored as they were driven (../shared/data/real/av2; skipped when absent).

The check is against the raw 200 Hz pose stream of each log, read here with pyarrow and differentiated by
local polynomial fits (numpy), not through the scene files or any helper of ours.
"""

import json

import numpy as np
import pytest

from tests.conftest import SHARED_DATA

AV2 = SHARED_DATA / "av2"
pytestmark = pytest.mark.real_data(AV2, "the Argoverse 2 logs")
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


@pytest.mark.slow   # about 50 s (a whole synth run on the real scenes): the slow job (scripts/test.sh --slow)
def test_a_logged_only_dataset_holds_the_real_drives_with_their_labels(logged_scores, tmp_path):
    """`synth --set dataset.logged_only=true`: the zero-shot real-world set, one sample per logged drive,
    labelled as `score --logged` labels it."""
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import FolderSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    _, records, root = logged_scores
    config = load_config(SynthConfig, None, ["dataset.logged_only=true", "dataset.num_samples=1000", "workers=2",
                                             "simulator.categories.candidates_per_category=2"])
    run_synth(config, tmp_path / "real", FolderSource(root / "scenes"), progress=False)
    samples = {}
    for split in ("train", "val", "test"):
        for line in (tmp_path / "real" / f"{split}.jsonl").read_text().splitlines():
            row = json.loads(line)
            samples[row["id"].split("--")[0]] = row["label"]
    assert samples == {r["scene_id"]: r["label"] for r in records}
    assert set(samples.values()) >= {"no_risk", "abnormal_acceleration", "illegal_lane_change"}
    verdicts = (tmp_path / "real" / "logged_verdicts.jsonl").read_text().splitlines()
    assert len(verdicts) == len(records)


def test_logged_drives_given_in_the_city_frame_score_the_same(logged_scores, tmp_path):
    """The logged futures written in AV2's city frame (with each scene's ego_pose_global) and scored with
    --frame global: the same verdicts as scoring them in the ego frame."""
    from drivemrp.render.score_job import score_candidates
    from drivemrp.sim.scene.files import list_scene_files, read_scene_shard

    _, records, root = logged_scores
    lines = []
    for path in list_scene_files(root / "scenes"):
        shard = read_scene_shard(path)
        for index, meta in enumerate(shard.metas):
            scene, _ = shard.scene(index)
            pose = meta.attributes["ego_pose_global"]
            c, s = np.cos(pose["heading_rad"]), np.sin(pose["heading_rad"])
            x, y = np.asarray(scene.ego.future_x_m, np.float64), np.asarray(scene.ego.future_y_m, np.float64)
            t = np.asarray(scene.time_s, np.float64)[scene.current_index + 1:]
            lines.append(json.dumps({"scene_id": meta.scene_id, "candidate_id": "logged", "t_s": t.round(3).tolist(),
                                     "x_m": (pose["x_m"] + c * x - s * y).tolist(),
                                     "y_m": (pose["y_m"] + s * x + c * y).tolist(),
                                     "heading_rad": (np.asarray(scene.ego.future_heading_rad, np.float64)
                                                     + pose["heading_rad"]).tolist()}))
    (tmp_path / "city.jsonl").write_text("\n".join(lines) + "\n")
    summary = score_candidates(root / "scenes", tmp_path / "city.jsonl", tmp_path / "out.jsonl", frame="global",
                               progress=False)
    assert not summary.errors and summary.num_scored == len(records)
    city = [json.loads(line) for line in (tmp_path / "out.jsonl").read_text().splitlines()]
    assert {r["scene_id"]: r["label"] for r in city} == {r["scene_id"]: r["label"] for r in records}
    by_id = {r["scene_id"]: r for r in records}
    for record in city:
        assert record["rules"]["collision"]["min_distance_m"] == pytest.approx(
            by_id[record["scene_id"]]["rules"]["collision"]["min_distance_m"], abs=0.01)
