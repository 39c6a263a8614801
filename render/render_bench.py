"""``drivemrp bench render`` and ``bench synth``: drawing and end-to-end dataset throughput, with baselines.

render: BEV images/s (the whole layout and trajectory per image; and per
sample when the scene's layout is drawn once, as the dataset writer does),
front views/s the same two ways, against the same BEV drawn with matplotlib.
Target (issue 4): the OpenCV BEV >= 20x the matplotlib one.

synth: the ``synth`` job from procedural scenes into a temporary folder, all
render workers, everything on disk; the baseline in the same run is the same
job with a single render process. Target: >= 100 samples/s on 2 cores.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from drivemrp.machine import describe_machine, print_bench_report

TARGET_BEV_SPEEDUP = 20.0
TARGET_SAMPLES_PER_S = 100.0
# Each measurement timed this many times, interleaved, the best pass kept (timeit's rule): on a shared 2-core
# machine a single pass of a second or two moved the ratio by a fifth between runs minutes apart.
REPEATS = 3


def _bench_samples(num_samples: int):
    """Scenes and synthesized rows to draw: ``[(scene, row), ...]`` of length ``num_samples``."""
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig
    from drivemrp.sim.sources.procedural.generator import generate_scene
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.model import index_scene, stack_scenes
    from drivemrp.sim.synthesis.kernel import synthesize
    from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig

    pairs = [generate_scene(ProceduralSceneConfig(), 7, i) for i in range(8)]
    scenes = stack_scenes([p[0] for p in pairs])
    batch = synthesize(scenes, SimulatorConfig(categories=CategoryConfig(candidates_per_category=8)), RulesConfig(),
                       seed=7, scene_ids=[p[1].scene_id for p in pairs])
    rows = np.arange(len(batch))[np.argsort(batch.arrays["scene_index"], kind="stable")]
    picked = rows[np.linspace(0, len(rows) - 1, num_samples).astype(int)]
    per_scene = [index_scene(scenes, k) for k in range(len(pairs))]   # one object per scene: the cache key
    return [(per_scene[int(batch.arrays["scene_index"][r])], {k: v[r] for k, v in batch.arrays.items()})
            for r in picked]


def _rate(count: int, seconds: float) -> float:
    return count / seconds if seconds > 0 else float("inf")


def _render_passes(samples: list, baseline_samples: list, bev_config, front_config) -> dict:
    """Each timed pass by name (a callable returning its seconds), warmed up once outside any timing."""
    from drivemrp.render.bev import draw_trajectory_bev, render_bev_base, road_user_forecast
    from drivemrp.render.front_view import draw_trajectory_front, render_front_base
    from drivemrp.render.matplotlib_bev import render_bev_matplotlib

    def traj(row):
        return row["trajectory.x_m"], row["trajectory.y_m"], row["trajectory.heading_rad"], row["trajectory.speed_mps"]

    def bev_trajectory(image, scene, row):  # draws in place on ``image``
        x, y, h, v = traj(row)
        # The closest-approach marks as synth draws them (their road users' t0 states read per sample here).
        draw_trajectory_bev(image, bev_config, x, y, h, v, ego_length_m=float(scene.ego.length_m),
                            ego_width_m=float(scene.ego.width_m),
                            rear_axle_to_center_m=float(scene.ego.rear_axle_to_center_m),
                            forecast=road_user_forecast(scene))
        return image

    def bev_full(scene, row):
        return bev_trajectory(render_bev_base(scene, bev_config), scene, row)

    def bev_draw(base, scene, row):
        return bev_trajectory(base.copy(), scene, row)

    def front_draw(base, scene, row):
        x, y, h, v = traj(row)
        return draw_trajectory_front(base, front_config, x, y, h, v, ego_width_m=float(scene.ego.width_m),
                                     ego_length_m=float(scene.ego.length_m),
                                     rear_axle_to_center_m=float(scene.ego.rear_axle_to_center_m))

    def one_pass(make_base, draw, *, cache_per_scene: bool) -> float:
        """Seconds to draw every sample; the scene's base is drawn once per scene or once per sample."""
        start, cached = time.perf_counter(), {}
        for scene, row in samples:
            if not cache_per_scene or id(scene) not in cached:
                cached = {id(scene): make_base(scene)}
            draw(cached[id(scene)], scene, row)
        return time.perf_counter() - start

    def matplotlib_pass() -> float:
        start = time.perf_counter()
        for scene, row in baseline_samples:   # with the closest-approach marks, as the OpenCV BEV draws them
            render_bev_matplotlib(scene, bev_config, row["trajectory.x_m"], row["trajectory.y_m"],
                                  row["trajectory.speed_mps"], row["trajectory.heading_rad"])
        return time.perf_counter() - start

    def bev_base(scene):
        return render_bev_base(scene, bev_config)

    def front_base(scene):
        return render_front_base(scene, front_config)

    passes = {"bev_full": lambda: one_pass(bev_base, bev_draw, cache_per_scene=False),
              "matplotlib": matplotlib_pass,
              "bev_cached": lambda: one_pass(bev_base, bev_draw, cache_per_scene=True),
              "front_full": lambda: one_pass(front_base, front_draw, cache_per_scene=False),
              "front_cached": lambda: one_pass(front_base, front_draw, cache_per_scene=True)}
    bev_draw(bev_base(samples[0][0]), *samples[0])               # warm-ups outside the timing
    front_draw(front_base(samples[0][0]), *samples[0])
    matplotlib_pass()
    return passes


def run_render_bench(*, num_samples: int, as_json: bool) -> int:
    import cv2

    from drivemrp.render.render_config import BevConfig, FrontViewConfig

    cv2.setNumThreads(1)
    bev_config, front_config = BevConfig(), FrontViewConfig()
    samples = _bench_samples(num_samples)
    baseline_samples = samples[: max(10, num_samples // 10)]
    passes = _render_passes(samples, baseline_samples, bev_config, front_config)
    # The passes interleaved, the best of each kept: the machine's pace drifts over the seconds a bench takes,
    # and the ratio compares the two sides at the same moments.
    best = {name: float("inf") for name in passes}
    for _ in range(REPEATS):
        for name, run in passes.items():
            best[name] = min(best[name], run())
    bev_full_s, bev_cached_s, matplotlib_s = best["bev_full"], best["bev_cached"], best["matplotlib"]
    front_full_s, front_cached_s = best["front_full"], best["front_cached"]

    machine = describe_machine()
    bev_rate, mpl_rate = _rate(len(samples), bev_full_s), _rate(len(baseline_samples), matplotlib_s)
    result = {"benchmark": "render", "machine": machine, "num_samples": len(samples),
              "bev_size_px": [bev_config.width_px, bev_config.height_px],
              "bev_images_per_s": round(bev_rate, 1),
              "bev_images_per_s_layout_cached": round(_rate(len(samples), bev_cached_s), 1),
              "front_views_per_s": round(_rate(len(samples), front_full_s), 1),
              "front_views_per_s_layout_cached": round(_rate(len(samples), front_cached_s), 1),
              "baseline_matplotlib_bev_images_per_s": round(mpl_rate, 2),
              "bev_speedup_vs_matplotlib": round(bev_rate / mpl_rate, 1),
              "target_bev_speedup": TARGET_BEV_SPEEDUP}
    return print_bench_report(result, [
        f"BEV (OpenCV, {bev_config.width_px}x{bev_config.height_px}): {bev_rate:8.1f} images/s whole, "
        f"{result['bev_images_per_s_layout_cached']:8.1f} images/s with the scene layout drawn once",
        f"front view ({front_config.width_px} px wide): {result['front_views_per_s']:8.1f} views/s whole, "
        f"{result['front_views_per_s_layout_cached']:8.1f} views/s with the scene view drawn once",
        f"baseline BEV (matplotlib Agg): {mpl_rate:8.2f} images/s -> OpenCV is "
        f"{result['bev_speedup_vs_matplotlib']:.1f}x faster (target {TARGET_BEV_SPEEDUP:.0f}x)"],
        as_json=as_json, note="; one process")


def run_synth_bench(config, *, num_samples: int, out_dir, as_json: bool) -> int:
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_job import run_synth

    machine = describe_machine()
    config = dataclasses.replace(config, dataset=dataclasses.replace(config.dataset, num_samples=num_samples))
    workers = config.workers or machine["cores"] or 1
    baseline_config = dataclasses.replace(config, workers=1,
                                          dataset=dataclasses.replace(config.dataset,
                                                                      num_samples=max(100, num_samples // 4)))
    results = {}
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-synth-") as folder:
        for name, cfg in (("baseline", baseline_config), ("synth", config)):
            target = (out_dir if (out_dir and name == "synth") else f"{folder}/{name}")
            start = time.perf_counter()
            summary = run_synth(cfg, target, ProceduralSource(cfg.procedural, cfg.seed), progress=False)
            seconds = time.perf_counter() - start
            results[name] = {"samples": summary["samples_written_now"], "seconds": round(seconds, 2),
                             "samples_per_s": round(_rate(summary["samples_written_now"], seconds), 1)}
    rate, baseline_rate = results["synth"]["samples_per_s"], results["baseline"]["samples_per_s"]
    result = {"benchmark": "synth", "machine": machine, "render_workers": workers, "synth": results["synth"],
              "baseline_one_render_process": results["baseline"], "speedup_vs_baseline": round(rate / baseline_rate, 2),
              "target_samples_per_s": TARGET_SAMPLES_PER_S, "ratio_to_target": round(rate / TARGET_SAMPLES_PER_S, 2),
              "seconds_for_10k_samples_estimate": round(10000 / rate, 1)}
    return print_bench_report(result, [
        f"baseline, one render process: {baseline_rate:8.1f} samples/s "
        f"({results['baseline']['samples']} samples in {results['baseline']['seconds']} s)",
        f"synth, {workers} render processes: {rate:8.1f} samples/s ({results['synth']['samples']} samples in "
        f"{results['synth']['seconds']} s, start-up and compilation included)",
        f"speedup vs baseline: {result['speedup_vs_baseline']:.2f}x; vs the {TARGET_SAMPLES_PER_S:.0f} samples/s "
        f"target: {result['ratio_to_target']:.2f}x"], as_json=as_json)


TARGET_RAY_OVERHEAD = 0.10


def run_synth_ray_bench(config, *, num_samples: int, ray_options, as_json: bool) -> int:
    """``bench synth --ray``: the same run on local processes and as Ray tasks, both timed here (Ray's start-up
    included); the overhead is 1 - ray samples/s / local samples/s, and the two datasets are compared byte for
    byte."""
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_job import run_synth

    machine = describe_machine()
    config = dataclasses.replace(config, dataset=dataclasses.replace(config.dataset, num_samples=num_samples))
    results, trees = {}, {}
    with tempfile.TemporaryDirectory(prefix="drivemrp-bench-synth-ray-") as folder:
        for name, options in (("local_processes", None), ("ray", ray_options)):
            start = time.perf_counter()
            summary = run_synth(config, f"{folder}/{name}", ProceduralSource(config.procedural, config.seed),
                                progress=False, ray=options)
            seconds = time.perf_counter() - start
            results[name] = {"samples": summary["samples_written_now"], "seconds": round(seconds, 2),
                             "samples_per_s": round(_rate(summary["samples_written_now"], seconds), 1)}
            root = Path(folder) / name
            trees[name] = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    local, ray_rate = results["local_processes"]["samples_per_s"], results["ray"]["samples_per_s"]
    overhead = 1.0 - ray_rate / local if local else float("nan")
    same = trees["local_processes"] == trees["ray"]
    result = {"benchmark": "synth_ray", "machine": machine, "ray_output": ray_options.output, **results,
              "overhead": round(overhead, 3), "target_overhead": TARGET_RAY_OVERHEAD, "identical_output": same}
    return print_bench_report(result, [
        f"local processes: {local:8.1f} samples/s ({results['local_processes']['samples']} samples in "
        f"{results['local_processes']['seconds']} s)",
        f"ray ({ray_options.output} output): {ray_rate:8.1f} samples/s ({results['ray']['samples']} samples in "
        f"{results['ray']['seconds']} s, Ray's start-up and each worker's compilation included)",
        f"overhead: {100 * overhead:.1f} % (target <= {100 * TARGET_RAY_OVERHEAD:.0f} %); identical output: {same}"],
        as_json=as_json)
