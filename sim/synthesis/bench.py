"""``drivemrp bench sim``: candidates solved and fully rule-checked per second.

Inputs: procedural scenes in dense traffic, padded to 64 agents x 30 future
steps x 512 line segments. Measured: the compiled synthesis kernel (targets,
polynomials, Frenet mapping, every rule, labels) for several batch sizes,
compile time apart, scene preparation apart. Baselines on the same scenes and
the same trajectories, in the same run: (a) a straightforward vectorised
NumPy implementation of the rule checks (every agent at every step, every
illegal segment); (b) the per-trajectory shapely approach of nuPlan and NAVSIM
(footprint polygons per step, ``distance`` / ``intersects`` against agent
polygons and map geometry).
"""

from __future__ import annotations

import json
import resource
import time

import jax
import numpy as np
import shapely

from drivemrp.config import load_config
from drivemrp.machine import describe_machine
from drivemrp.sim.geometry import box_corners, box_distance, segments_cross
from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
from drivemrp.sim.sources.procedural.generator import generate_scene
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import LineType, drivable_rings, stack_scenes
from drivemrp.sim.synthesis.prepare import prepare_scenes, raster_geometry
from drivemrp.sim.synthesis.kernel import compiled_kernel, scene_keys
from drivemrp.sim.synthesis.config import SimulatorConfig

TARGET_CANDIDATES_PER_S = 100_000
CANDIDATES_PER_CATEGORY = 128  # 640 candidates per scene


def _bench_scenes(count: int):
    config = load_config(ProceduralSceneConfig, None, ["traffic.vehicles_per_100m_per_lane=[5.0, 8.0]",
                                                       "traffic.pedestrians=[3, 6]"])
    items = [generate_scene(config, 4242, i) for i in range(count)]
    return stack_scenes([s for s, _ in items]), [m.scene_id for _, m in items]


def _time(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _numpy_rules(prepared, out, scene: int, rows: np.ndarray, rules: RulesConfig, config: SimulatorConfig):
    """Baseline (a): the same rules, brute force in NumPy, on the kernel's trajectories."""
    x = out["trajectory.x_m"][scene, rows]
    y = out["trajectory.y_m"][scene, rows]
    h = out["trajectory.heading_rad"][scene, rows]
    r2c, length, width = (float(np.asarray(v)[scene]) for v in (prepared.ego_rear_to_center, prepared.ego_length,
                                                                 prepared.ego_width))
    cx, cy = x + r2c * np.cos(h), y + r2c * np.sin(h)
    ego = np.stack([cx, cy, h, np.full_like(cx, length), np.full_like(cx, width)], -1)       # (N, F, 5)
    agents = np.asarray(prepared.agent_box[scene])                                           # (A, F, 5)
    valid = np.asarray(prepared.agent_valid[scene])
    distance = box_distance(ego[:, None], agents[None])                                       # (N, A, F)
    collision = ((distance < rules.collision_margin_m) & valid[None]).any((1, 2))
    accel = out["trajectory.accel_lon_mps2"][scene, rows]
    kernel = np.ones(5)
    over = np.apply_along_axis(lambda m: np.convolve(m, kernel, "valid").max() >= 5, 1,
                               (accel > rules.max_longitudinal_accel_mps2).astype(float))
    corners = box_corners(cx, cy, h, np.full_like(cx, length), np.full_like(cx, width))      # (N, F, 4, 2)
    table = np.asarray(prepared.bin_segments[scene]).reshape(-1, 4)
    table = table[table[:, 0] < 1e5]
    unique = np.unique(table, axis=0)
    crossed = segments_cross(corners[:, :-1, :, None], corners[:, 1:, :, None],
                             unique[None, None, None, :, :2], unique[None, None, None, :, 2:]).any((1, 2, 3))
    departure = _numpy_raster_lookup(np.asarray(prepared.drivable_distance[scene]), corners, config).max((1, 2))
    return collision, over, crossed, departure


def _numpy_raster_lookup(raster, points, config: SimulatorConfig):
    """Bilinear raster lookup in plain NumPy (the kernel's is in JAX)."""
    x0, y0, res = raster_geometry(config)
    height, width = raster.shape
    u = (points[..., 0] - x0) / res - 0.5
    v = (points[..., 1] - y0) / res - 0.5
    u0 = np.clip(np.floor(u), 0, width - 2).astype(int)
    v0 = np.clip(np.floor(v), 0, height - 2).astype(int)
    fu, fv = np.clip(u - u0, 0, 1), np.clip(v - v0, 0, 1)
    top = raster[v0, u0] * (1 - fu) + raster[v0, u0 + 1] * fu
    bottom = raster[v0 + 1, u0] * (1 - fu) + raster[v0 + 1, u0 + 1] * fu
    inside = (u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)
    return np.where(inside, top * (1 - fv) + bottom * fv, 1e3)


def _shapely_rules(scenes, prepared, out, scene: int, rows: np.ndarray, rules: RulesConfig):
    """Baseline (b): per trajectory and per step, shapely polygons as nuPlan / NAVSIM do."""
    road = jax.tree_util.tree_map(lambda leaf: np.asarray(leaf)[scene], scenes.road_map)
    illegal = np.isin(road.line_type, [LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE]) & road.line_valid
    lines = shapely.STRtree(shapely.linestrings(np.stack([road.line_start_xy_m[illegal],
                                                          road.line_end_xy_m[illegal]], 1)))
    outer, holes = drivable_rings(road)
    drivable = shapely.difference(shapely.union_all([shapely.Polygon(r) for r in outer]),
                                  shapely.union_all([shapely.Polygon(r) for r in holes]))
    agents = np.asarray(prepared.agent_box[scene])
    valid = np.asarray(prepared.agent_valid[scene])
    agent_polygons = [shapely.polygons(box_corners(*np.moveaxis(agents[valid[:, f], f], -1, 0)))
                      for f in range(agents.shape[1])]
    r2c, length, width = (float(np.asarray(v)[scene]) for v in (prepared.ego_rear_to_center, prepared.ego_length,
                                                                 prepared.ego_width))
    results = []
    for row in rows:
        x, y, h = (out[f"trajectory.{k}"][scene, row] for k in ("x_m", "y_m", "heading_rad"))
        collided, departed = False, False
        corners = box_corners(x + r2c * np.cos(h), y + r2c * np.sin(h), h, length, width)
        for f in range(len(x)):
            footprint = shapely.Polygon(corners[f])
            if len(agent_polygons[f]) and (shapely.distance(footprint, agent_polygons[f]) < rules.collision_margin_m).any():
                collided = True
            if drivable.distance(footprint) > rules.drivable_tolerance_m:
                departed = True
        crossed = any(len(lines.query(shapely.LineString(corners[:, k]), predicate="intersects")) for k in range(4))
        results.append((collided, departed, crossed))
    return results


def _cpu_rate(kernel, prepared, keys, candidates: int, repeats: int) -> float | None:
    """Candidates/s of the same kernel on the host CPU when JAX's default device is an accelerator (the
    baseline a GPU figure is read against), else None."""
    if jax.default_backend() == "cpu":
        return None
    cpu_inputs = jax.device_put((prepared, keys), jax.devices("cpu")[0])
    jax.block_until_ready(kernel(*cpu_inputs))  # compiles for the CPU
    return candidates / _time(lambda: jax.block_until_ready(kernel(*cpu_inputs)), repeats)


def _print_report(report: dict) -> None:
    print(f"machine: {report['machine']['cpu']}, {report['machine']['cores']} cores; JAX {jax.__version__} on "
          f"{report['devices']} x {report['device']}")
    setting = report["setting"]
    print(f"setting: {setting['agents']} agents ({setting['agents_present_mean']:.0f} present) x "
          f"{setting['future_steps']} steps x {setting['line_segments']} segments, "
          f"{setting['candidates_per_scene']} candidates per scene, every rule on")
    for size in report["per_batch_size"]:
        print(f"  batch {size['candidates']:>6} candidates: {size['candidates_per_s']:>10.0f} candidates/s")
    print(f"compile {report['compile_s']} s; scene preparation {report['prep_ms_per_scene']} ms per scene")
    print(f"baseline NumPy (brute force): {report['numpy_candidates_per_s']:10.0f} candidates/s "
          f"-> speedup {report['speedup_vs_numpy']}x")
    print(f"baseline shapely per trajectory: {report['shapely_candidates_per_s']:8.1f} candidates/s "
          f"-> speedup {report['speedup_vs_shapely']}x")
    if "cpu_candidates_per_s" in report:
        print(f"the same kernel on the host CPU ({report['cpu_batch']} candidates): "
              f"{report['cpu_candidates_per_s']:10.0f} candidates/s -> speedup {report['speedup_vs_cpu']}x")
    best = report["candidates_per_s"]
    print(f"best {best:.0f} candidates/s vs target {TARGET_CANDIDATES_PER_S}: "
          f"{best / TARGET_CANDIDATES_PER_S:.2f}x; peak memory {report['peak_rss_gib']:.2f} GiB")


def run_sim_bench(*, quick: bool, as_json: bool, scene_counts: tuple[int, ...] | None = None) -> int:
    """``scene_counts``: the batch sizes, in scenes of 640 candidates (default 2, 8, 25, 100; 2, 8 quick);
    an accelerator needs larger batches to be busy."""
    machine = describe_machine()
    config = load_config(SimulatorConfig, None, [f"categories.candidates_per_category={CANDIDATES_PER_CATEGORY}"])
    rules = RulesConfig()
    per_scene = 5 * CANDIDATES_PER_CATEGORY
    scene_counts = tuple(scene_counts or ((2, 8) if quick else (2, 8, 25, 100)))
    repeats = 2 if quick else 3
    scenes, ids = _bench_scenes(max(scene_counts))
    prepare_scenes(jax.tree_util.tree_map(lambda leaf: leaf[:1], scenes), config, rules)  # imports, caches
    start = time.perf_counter()
    prepared_all = prepare_scenes(scenes, config, rules)
    prep_s_per_scene = (time.perf_counter() - start) / max(scene_counts)
    agents_present = float(np.asarray(prepared_all.agent_valid[:, :, 0]).sum(-1).mean())
    keys_all = scene_keys(0, ids)
    kernel = compiled_kernel(config, rules, 0.1)
    sizes = []
    compile_s = None
    out = None
    for count in scene_counts:
        prepared = jax.tree_util.tree_map(lambda leaf: leaf[:count], prepared_all)
        keys = keys_all[:count]
        device_inputs = jax.device_put((prepared, keys))
        start = time.perf_counter()
        result = kernel(*device_inputs)
        jax.block_until_ready(result)
        first = time.perf_counter() - start
        seconds = _time(lambda: jax.block_until_ready(kernel(*device_inputs)), repeats)
        compile_s = first - seconds if compile_s is None else compile_s
        candidates = count * per_scene
        sizes.append({"candidates": candidates, "scenes": count, "seconds": round(seconds, 4),
                      "candidates_per_s": round(candidates / seconds, 1)})
        out = {k: np.asarray(v) for k, v in result.items()}
    best = max(sizes, key=lambda s: s["candidates_per_s"])
    cpu_count = min(scene_counts[-1], 25)
    cpu_rate = _cpu_rate(kernel, jax.tree_util.tree_map(lambda leaf: leaf[:cpu_count], prepared_all),
                         keys_all[:cpu_count], cpu_count * per_scene, repeats)

    # Baselines on candidates of the first scenes (the same trajectories the kernel produced).
    baseline_scenes = range(min(2 if quick else 6, scene_counts[-1]))
    numpy_rows = np.arange(64 if quick else 160)
    numpy_s = sum(_time(lambda b=b: _numpy_rules(prepared_all, out, b, numpy_rows, rules, config), 1)
                  for b in baseline_scenes)
    numpy_rate = len(numpy_rows) * len(baseline_scenes) / numpy_s
    shapely_rows = np.arange(8 if quick else 40)
    shapely_s = sum(_time(lambda b=b: _shapely_rules(scenes, prepared_all, out, b, shapely_rows, rules), 1)
                    for b in baseline_scenes)
    shapely_rate = len(shapely_rows) * len(baseline_scenes) / shapely_s
    peak_rss_gib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2

    report = {"benchmark": "sim", "machine": machine, "jax": jax.__version__,
              "device": str(jax.devices()[0].device_kind), "devices": len(jax.devices()),
              "setting": {"agents": int(prepared_all.agent_box.shape[1]), "agents_present_mean": round(agents_present, 1),
                          "future_steps": int(prepared_all.agent_box.shape[2]),
                          "line_segments": int(scenes.road_map.line_type.shape[1]), "candidates_per_scene": per_scene},
              "candidates_per_s": best["candidates_per_s"], "best_batch": best["candidates"],
              "compile_s": round(compile_s, 2), "prep_ms_per_scene": round(prep_s_per_scene * 1000, 2),
              "numpy_candidates_per_s": round(numpy_rate, 1), "shapely_candidates_per_s": round(shapely_rate, 2),
              "speedup_vs_numpy": round(best["candidates_per_s"] / numpy_rate, 1),
              "speedup_vs_shapely": round(best["candidates_per_s"] / shapely_rate, 1),
              "target_candidates_per_s": TARGET_CANDIDATES_PER_S, "peak_rss_gib": round(peak_rss_gib, 2),
              "per_batch_size": sizes, "quick": quick}
    if cpu_rate is not None:
        report["cpu_candidates_per_s"] = round(cpu_rate, 1)
        report["cpu_batch"] = cpu_count * per_scene
        report["speedup_vs_cpu"] = round(best["candidates_per_s"] / cpu_rate, 1)
    _print_report(report)
    if as_json:
        print(json.dumps(report))
    return 0
