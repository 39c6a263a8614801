"""The AV2 motion-forecasting reader on the real scenario in ../shared/data/real/av2 (skipped when absent)."""

import shutil

import numpy as np
import pytest

from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene.model import AgentType, SceneLimits, scene_from_flat
from tests.conftest import SHARED_DATA

FOLDER = SHARED_DATA / "av2" / "forecasting_0a1e6f0a"
pytestmark = pytest.mark.real_data(FOLDER, "the Argoverse 2 motion-forecasting scenario")


def _raw():
    import pyarrow.parquet as parquet

    return parquet.read_table(next(FOLDER.glob("scenario_*.parquet"))).to_pandas()


@pytest.fixture(scope="module")
def scenario():
    from drivemrp.sim.sources.av2.forecasting import Av2ForecastScenario
    from drivemrp.sim.sources.av2.log_reader import read_vector_map

    sc = Av2ForecastScenario(FOLDER)
    return sc, read_vector_map(sc.map_path)


@pytest.fixture(scope="module")
def built(scenario):
    sc, vmap = scenario
    anchor = sc.anchors(SceneLimits(), 1.0)[1]
    flat, meta = sc.build_scene(anchor, vmap, SceneLimits(), 80.0)
    return anchor, scene_from_flat(flat), meta


def _in_av_frame(raw, anchor, xy):
    """Independent transform: the AV's raw pose at ``anchor`` as the origin, its heading as +x."""
    av = raw[(raw.track_id == "AV") & (raw.timestep == anchor)].iloc[0]
    c, s = np.cos(av.heading), np.sin(av.heading)
    dx, dy = xy[..., 0] - av.position_x, xy[..., 1] - av.position_y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], -1)


def test_anchors_cover_the_scenario_with_full_history_and_future(scenario):
    sc, _ = scenario
    anchors = sc.anchors(SceneLimits(), 1.0)
    assert anchors[0] == 20 and anchors[-1] <= sc.num_steps - 1 - 30 and np.all(np.diff(anchors) == 10)


def test_scene_validates_and_carries_the_map(built):
    _, scene, meta = built
    scene.validate(source=str(FOLDER))
    assert meta.source == "av2" and meta.location == "austin" and meta.camera_image_path is None
    assert not bool(scene.camera.present)
    assert np.asarray(scene.road_map.lane_centerline_valid).any(-1).sum() >= 3
    assert np.asarray(scene.road_map.line_valid).sum() > 10


def test_t0_agents_and_velocities_equal_the_raw_rows(built):
    anchor, scene, meta = built
    raw = _raw()
    now = raw[raw.timestep == anchor].set_index("track_id")
    av = now.loc["AV"]
    agents, t0 = scene.agents, scene.current_index
    checked = 0
    for slot, track in enumerate(meta.attributes["track_uuids"]):
        if track in now.index and bool(agents.valid[slot, t0]):
            row = now.loc[track]
            expected = _in_av_frame(raw, anchor, np.array([row.position_x, row.position_y]))
            assert float(agents.x_m[slot, t0]) == pytest.approx(expected[0], abs=1e-3)
            assert float(agents.y_m[slot, t0]) == pytest.approx(expected[1], abs=1e-3)
            assert float(np.hypot(agents.vx_mps[slot, t0], agents.vy_mps[slot, t0])) == pytest.approx(
                float(np.hypot(row.velocity_x, row.velocity_y)), abs=1e-3)
            checked += 1
    assert checked >= 10
    assert float(np.hypot(scene.ego.vx_mps[-1], scene.ego.vy_mps[-1])) == pytest.approx(
        float(np.hypot(av.velocity_x, av.velocity_y)), abs=1e-3)
    present = np.asarray(agents.valid).any(-1)
    types = set(np.asarray(agents.agent_type)[present].tolist())
    assert {AgentType.VEHICLE, AgentType.PEDESTRIAN} <= types
    vehicles = present & (np.asarray(agents.agent_type) == AgentType.VEHICLE)
    assert np.allclose(np.asarray(agents.length_m)[vehicles], 4.0)   # AV2's own estimate (no sizes in the data)


def test_history_and_logged_future_follow_the_av_track(built):
    anchor, scene, _ = built
    raw = _raw()
    av = raw[raw.track_id == "AV"].set_index("timestep")
    limits = SceneLimits()
    past = av.loc[anchor - limits.num_history_steps:anchor]
    future = av.loc[anchor + 1:anchor + limits.num_future_steps]
    expected_past = _in_av_frame(raw, anchor, past[["position_x", "position_y"]].to_numpy())
    expected_future = _in_av_frame(raw, anchor, future[["position_x", "position_y"]].to_numpy())
    np.testing.assert_allclose(np.stack([scene.ego.x_m, scene.ego.y_m], -1), expected_past, atol=1e-3)
    np.testing.assert_allclose(np.stack([scene.ego.future_x_m, scene.ego.future_y_m], -1), expected_future, atol=1e-3)
    assert np.asarray(scene.ego.future_valid).all() and np.asarray(scene.ego.valid).all()
    # The acceleration is the change of the logged velocity: integrating it over the history recovers it.
    speed = np.hypot(np.asarray(scene.ego.vx_mps), np.asarray(scene.ego.vy_mps))
    assert abs(float(np.asarray(scene.ego.ax_mps2)[1:-1].mean()) * 1.8 - (speed[-2] - speed[1])) < 0.5


@pytest.mark.slow   # heavy; in the slow job to keep the main run near 10 min
def test_synthesis_runs_on_forecasting_scenes_with_the_logged_future(scenario):
    from drivemrp.config import load_config
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.model import stack_scenes
    from drivemrp.sim.synthesis.kernel import synthesize
    from drivemrp.sim.synthesis.config import SimulatorConfig

    sc, vmap = scenario
    scenes = [scene_from_flat(sc.build_scene(a, vmap, SceneLimits(), 80.0)[0]) for a in sc.anchors(SceneLimits(), 1.0)]
    config = load_config(SimulatorConfig, None, ["categories.candidates_per_category=8"])
    batch = synthesize(stack_scenes(scenes), config, RulesConfig(), seed=0)
    # AV2 lane segments are short: the ego's lane continued through its successors reaches the horizon.
    assert batch.stats["scenes_skipped"] == {}, batch.stats
    logged = batch.arrays["logged_future"]
    assert logged.sum() >= len(scenes) // 2, batch.stats    # the driver's own future, kept as no risk
    assert (batch.arrays["label"][logged] == 0).all()
    # The kept logged candidates are the logged drive as driven: every pose (no refit).
    for row in np.flatnonzero(logged):
        scene = scenes[batch.arrays["scene_index"][row]]
        error = np.hypot(batch.arrays["trajectory.x_m"][row] - np.asarray(scene.ego.future_x_m),
                         batch.arrays["trajectory.y_m"][row] - np.asarray(scene.ego.future_y_m))
        assert error.max() < 1e-3
    verdicts = [v for v in batch.stats["logged_verdicts"] if v is not None]
    assert len(verdicts) == len(scenes) and sum(v["feasible"] for v in verdicts) == len(verdicts)


def test_bad_scenarios_are_named(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as parquet

    from drivemrp.sim.sources.av2.forecasting import Av2ForecastScenario

    with pytest.raises(DriveMRPError, match="no scenario_"):
        Av2ForecastScenario(tmp_path)
    raw = _raw()
    map_file = next(FOLDER.glob("log_map_archive_*.json"))

    def write(name, frame):
        folder = tmp_path / name
        folder.mkdir()
        shutil.copy(map_file, folder / map_file.name)
        parquet.write_table(pa.Table.from_pandas(frame, preserve_index=False), folder / "scenario_x.parquet")
        return folder

    with pytest.raises(DriveMRPError, match="missing column.*heading"):
        Av2ForecastScenario(write("no_heading", raw.drop(columns=["heading"])))
    with pytest.raises(DriveMRPError, match="no track 'AV'"):
        Av2ForecastScenario(write("no_av", raw[raw.track_id != "AV"]))
    broken = raw.copy()
    broken.loc[broken.index[3], "position_x"] = np.nan
    with pytest.raises(DriveMRPError, match="position_x has NaN"):
        Av2ForecastScenario(write("nan", broken))
    sc = Av2ForecastScenario(write("fine", raw))
    with pytest.raises(DriveMRPError, match="not a multiple of the 0.1 s step"):
        sc.anchors(SceneLimits(dt_s=0.05), 1.0)
    (tmp_path / "fine" / map_file.name).unlink()
    with pytest.raises(DriveMRPError, match="no log_map_archive"):
        Av2ForecastScenario(tmp_path / "fine")
