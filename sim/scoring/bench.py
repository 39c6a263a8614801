"""``drivemrp bench score``: given candidates scored per second with every rule, vs shapely per trajectory.

The setting of ``bench sim``: procedural scenes in dense traffic padded to 64 agents x 30 future steps x 512
line segments, 640 candidates per scene. The candidates are the synthesis kernel's trajectories, handed in as
plain poses (x, y on the 0.1 s grid; heading read from the path, the costlier case). Measured: the compiled
scoring kernel (resampling, Savitzky-Golay kinematics, the standstill-guarded heading, every rule, the
collision classes, labels) for several batch sizes, compile time and scene preparation apart; and the whole
``score_trajectories`` call with prepared scenes (host side included). Baseline in the same run: the
per-trajectory shapely check of nuPlan and NAVSIM (``bench sim``'s) on the same candidates.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from drivemrp.config import load_config
from drivemrp.machine import describe_machine
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scoring.api import GivenTrajectories, score_trajectories
from drivemrp.sim.scoring.config import ScoringConfig
from drivemrp.sim.synthesis.bench import CANDIDATES_PER_CATEGORY, _bench_scenes, _shapely_rules, _time
from drivemrp.sim.synthesis.config import SimulatorConfig
from drivemrp.sim.synthesis.kernel import compiled_kernel, scene_keys
from drivemrp.sim.synthesis.prepare import prepare_scenes

TARGET_CANDIDATES_PER_S = 100_000
TARGET_SPEEDUP_VS_SHAPELY = 100


def run_score_bench(*, quick: bool) -> dict:
    """Print the kernel's figures; return them (the command adds the job's and prints the JSON)."""
    machine = describe_machine()
    config = load_config(SimulatorConfig, None, [f"categories.candidates_per_category={CANDIDATES_PER_CATEGORY}"])
    rules, scoring = RulesConfig(), ScoringConfig()
    scene_counts = (2, 8) if quick else (2, 8, 25)
    # Best of several runs (as timeit reports): this machine's speed drifts by up to 1.5x within minutes.
    repeats = 2 if quick else 10
    scenes, ids = _bench_scenes(max(scene_counts))
    prepared_all = prepare_scenes(scenes, config, rules)
    # The candidates: the synthesis kernel's trajectories of these scenes, as poses only.
    synthesized = {k: np.asarray(v) for k, v in compiled_kernel(config, rules, 0.1)(
        prepared_all, scene_keys(0, ids)).items()}
    future_t = np.asarray(scenes.time_s[0])[scenes.current_index + 1:]
    sizes, compile_s = [], None
    for count in scene_counts:
        subset = jax.tree_util.tree_map(lambda leaf: leaf[:count], scenes)
        # On the device once, as a caller scoring many candidate sets on the same scenes would keep them.
        prepared = jax.device_put(jax.tree_util.tree_map(lambda leaf: leaf[:count], prepared_all))
        given = GivenTrajectories(time_s=future_t, x_m=synthesized["trajectory.x_m"][:count],
                                  y_m=synthesized["trajectory.y_m"][:count])

        def call():
            return score_trajectories(subset, given, rules=rules, config=config, scoring=scoring, prepared=prepared)

        start = time.perf_counter()
        scores = call()
        first = time.perf_counter() - start
        seconds = _time(call, repeats)
        compile_s = first - seconds if compile_s is None else compile_s
        candidates = len(scores)
        sizes.append({"candidates": candidates, "scenes": count, "seconds": round(seconds, 4),
                      "candidates_per_s": round(candidates / seconds, 1)})
    best = max(sizes, key=lambda s: s["candidates_per_s"])
    baseline_scenes = range(2)
    rows = np.arange(8 if quick else 40)
    shapely_s = sum(_time(lambda b=b: _shapely_rules(scenes, prepared_all, synthesized, b, rows, rules), 1)
                    for b in baseline_scenes)
    shapely_rate = len(rows) * len(baseline_scenes) / shapely_s
    agreement = float((scores.labels == synthesized["label"][:scene_counts[-1]]).mean())
    report = {"benchmark": "score", "machine": machine, "jax": jax.__version__,
              "device": str(jax.devices()[0].device_kind),
              "setting": {"agents": int(prepared_all.agent_box.shape[1]),
                          "future_steps": int(prepared_all.agent_box.shape[2]),
                          "line_segments": int(scenes.road_map.line_type.shape[1]),
                          "candidates_per_scene": 5 * CANDIDATES_PER_CATEGORY, "heading": "from the path"},
              "candidates_per_s": best["candidates_per_s"], "best_batch": best["candidates"],
              "compile_s": round(compile_s, 2), "shapely_candidates_per_s": round(shapely_rate, 2),
              "speedup_vs_shapely": round(best["candidates_per_s"] / shapely_rate, 1),
              "label_agreement_with_synthesis": round(agreement, 4),
              "target_candidates_per_s": TARGET_CANDIDATES_PER_S,
              "target_speedup_vs_shapely": TARGET_SPEEDUP_VS_SHAPELY, "per_batch_size": sizes, "quick": quick}
    print(f"machine: {machine['cpu']}, {machine['cores']} cores; JAX {jax.__version__} on {report['device']}")
    print(f"setting: {report['setting']['agents']} agents x {report['setting']['future_steps']} steps x "
          f"{report['setting']['line_segments']} segments, {report['setting']['candidates_per_scene']} given "
          f"candidates per scene (poses only), every rule on")
    for size in sizes:
        print(f"  batch {size['candidates']:>6} candidates: {size['candidates_per_s']:>10.0f} candidates/s "
              f"(score_trajectories, scene preparation apart)")
    print(f"compile {report['compile_s']} s")
    print(f"baseline shapely per trajectory: {shapely_rate:8.1f} candidates/s -> speedup "
          f"{report['speedup_vs_shapely']}x (target {TARGET_SPEEDUP_VS_SHAPELY}x)")
    print(f"labels equal to the synthesis kernel's on the same paths: {agreement:.2%}")
    print(f"best {best['candidates_per_s']:.0f} candidates/s vs target {TARGET_CANDIDATES_PER_S}: "
          f"{best['candidates_per_s'] / TARGET_CANDIDATES_PER_S:.2f}x")
    return report
