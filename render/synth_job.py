"""``drivemrp synth``: scenes -> simulator -> render -> captions -> the dataset folder, resumable and shardable.

The run is cut into ``dataset.work_units`` units (see ``scene_sources``). For
each unit the main process draws scenes, runs the simulator in fixed-size
batches (one compilation), picks samples against the unit's label quotas and
hands each scene's samples to a pool of render processes, which write the
sample folders atomically. When all of a unit's samples are on disk its record
``units/unit-NNNNN.json`` is written; a rerun loads finished units, redoes the
rest (sample folders already whole are read back, not drawn again) and ends
with the same bytes as an uninterrupted run. ``--shard-index/--num-shards``
runs every ``num_shards``-th unit; ``drivemrp dataset merge`` joins shards.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import threading
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np

from drivemrp import __version__
from drivemrp.atomic_io import atomic_write_text
from drivemrp.config import config_to_dict
from drivemrp.errors import DriveMRPError
from drivemrp.safe_paths import UnsafePathError, resolve_inside
from drivemrp.worker_processes import worker_context
from drivemrp.render.dataset_assembly import assemble_dataset
from drivemrp.render.front_view import with_front_camera
from drivemrp.render.run_folder import load_unit, prepare_out_dir, run_folder_lock, unit_path
from drivemrp.render.sample_selection import (DRAWN, MULTI_FLAG, SIDEWAYS_COLLISIONS, TRANSPLANTED, LateralBalance,
                                              label_quotas, multi_flag_budgets, sample_id, select_scene_samples,
                                              sideways_collision_budget, split_for_log, transplant_budgets,
                                              unit_quotas)
from drivemrp.render.sample_writer import SceneTask, render_scene_task
from drivemrp.render.scene_prefetch import ScenePrefetch, init_synth_worker, prefetch_shared
from drivemrp.render.synth_config import SynthConfig
from drivemrp.render.synth_worker_modules import SYNTH_WORKER_MODULES
from drivemrp.risk_labels import LABELS_IN_ORDER, RiskLabel
from drivemrp.sim.scene.model import index_scene, stack_scenes
from drivemrp.sim.scoring.foresight import collisions_at_constant_velocity, label_with_collision
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.sample_values import SynthSample
from drivemrp.sim.synthesis.prepare import assemble_prepared
from drivemrp.sim.synthesis.targets import CATEGORY_ORDER
from drivemrp.sim.synthesis.transplants import SCENE_LABELS, DonorPool, score_transplants

def config_fingerprint(config: SynthConfig, source: dict) -> str:
    """What decides the dataset's bytes: the config (without the worker count) and the source."""
    data = config_to_dict(dataclasses.replace(config, workers=0))
    return hashlib.sha256(json.dumps([data, source, __version__], sort_keys=True).encode("utf-8")).hexdigest()[:16]


@dataclasses.dataclass
class _Unit:
    index: int
    quota: dict
    pending: list = dataclasses.field(default_factory=list)   # AsyncResults of render tasks
    errors: list = dataclasses.field(default_factory=list)
    logged_verdicts: list = dataclasses.field(default_factory=list)
    stats: dict = dataclasses.field(default_factory=lambda: {"scenes_used": 0, "generated": Counter(),
                                                             "kept_by_rules": Counter(), "dropped": Counter(),
                                                             "selection_rejected": Counter(),
                                                             "logged_future": Counter(),
                                                             "transplants_scored": Counter(),
                                                             "transplanted_samples": Counter()})
    done_drawing: bool = False


def _add(counter: Counter, values: dict) -> None:
    for key, value in values.items():
        counter[key] += value


class _Progress:
    def __init__(self, total: int, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="sample", desc="synth", disable=not enabled, dynamic_ncols=True,
                        smoothing=0.05)
        self.lock = threading.Lock()

    def add(self, count: int) -> None:
        with self.lock:
            self.bar.update(count)


def effective_work_units(config: SynthConfig, source) -> int:
    """``dataset.work_units``, fewer for a finite source (scene files): each unit gets at least
    ``dataset.min_scenes_per_unit`` scenes, so that 39 scenes are not cut into 16 units of 2-3 scenes that can
    never fill their quotas. A function of the config and the source's size only, so resume and sharding hold."""
    ds = config.dataset
    num_scenes = getattr(source, "num_scenes", None)
    if num_scenes is None:
        return ds.work_units
    return max(1, min(ds.work_units, num_scenes // ds.min_scenes_per_unit))


def _is_budget(key: str) -> bool:
    """Keys of ``remaining`` that are budgets within a label's quota, not quotas to fill."""
    return key == SIDEWAYS_COLLISIONS or key.startswith((TRANSPLANTED, DRAWN, MULTI_FLAG))


def _with_transplants(batch, batch_scenes, prepared, metas, pool: DonorPool | None, config: SynthConfig, unit: _Unit):
    """The batch's kept rows followed by its transplanted twins (their pool filled with this batch first);
    returns (arrays, donor label per row (-1: drawn here), donors per row (None: drawn here))."""
    native = len(batch.arrays["label"])
    if pool is None:
        return batch.arrays, np.full(native, -1), [None] * native
    tc = config.transplants
    scene_ids = [m.scene_id for m in metas]
    pool.add(batch.arrays, scene_ids, prepared)
    twins, donors = score_transplants(
        batch_scenes, prepared, scene_ids, pool, config=config.simulator, rules=config.rules,
        paths_per_scene=tc.paths_per_scene, speed_tolerance_mps=tc.speed_tolerance_mps,
        accel_tolerance_mps2=tc.accel_tolerance_mps2, labels=SCENE_LABELS,
        first_candidate_index=len(CATEGORY_ORDER) * config.simulator.categories.candidates_per_category)
    for d, label in zip(donors, twins.get("label", [])):
        unit.stats["transplants_scored"][f"{LABELS_IN_ORDER[d.label]} -> {LABELS_IN_ORDER[int(label)]}"] += 1
    if not donors:
        return batch.arrays, np.full(native, -1), [None] * native
    arrays = {name: np.concatenate([value, twins[name]]) for name, value in batch.arrays.items()}
    return arrays, np.r_[np.full(native, -1), [d.label for d in donors]], [None] * native + donors


def _labels_at_constant_velocity(batch_scenes, prepared, arrays, rows: np.ndarray, future_time_s,
                                 config: SynthConfig) -> dict[int, int]:
    """The label (RiskLabel) of each of ``rows`` with every road user kept at its t0 velocity: what a picture of
    t0 can foresee (:mod:`drivemrp.sim.scoring.foresight`). One scoring call for the batch, each scene's rows
    padded to a power of two, at least 32 (so that one shape compiles for the chosen rows), the padding a
    standstill at the origin."""
    rows = np.asarray(rows, int)
    if not len(rows):
        return {}
    scene_index = np.asarray(arrays["scene_index"])[rows]
    B, F = len(batch_scenes.time_s), len(future_time_s)
    per_scene = [rows[scene_index == k] for k in range(B)]
    width = max(32, 1 << (max(len(mine) for mine in per_scene) - 1).bit_length())
    x, y = np.zeros((B, width, F)), np.zeros((B, width, F))
    for k, mine in enumerate(per_scene):
        x[k, :len(mine)] = arrays["trajectory.x_m"][mine]
        y[k, :len(mine)] = arrays["trajectory.y_m"][mine]
    collides = collisions_at_constant_velocity(batch_scenes, prepared, np.asarray(future_time_s, np.float64), x, y,
                                               rules=config.rules, config=config.simulator)
    out = {}
    for k, mine in enumerate(per_scene):
        out.update(zip(mine.tolist(), label_with_collision(arrays["flags"][mine], collides[k, :len(mine)]).tolist()))
    return out


def _unit_budgets(unit: _Unit, config: SynthConfig):
    """What the unit must fill (its label quotas) and the budgets within them; the donor pool and the lateral
    balance where the config asks for them."""
    ds = config.dataset
    # A logged-only set has one quota, the unit's total: each scene gives its logged drive, whatever its label.
    remaining = {"logged": sum(unit.quota.values())} if ds.logged_only else dict(unit.quota)
    if not ds.logged_only and ds.max_sideways_collision_share < 1.0:
        remaining[SIDEWAYS_COLLISIONS] = sideways_collision_budget(unit.quota, ds.max_sideways_collision_share)
    if not ds.logged_only and ds.min_single_flag_share > 0.0:
        remaining.update(multi_flag_budgets(unit.quota, ds.min_single_flag_share))
    donor_pool = None
    if not ds.logged_only and config.transplants.share > 0:
        remaining.update(transplant_budgets(unit.quota, SCENE_LABELS, config.transplants.share))
        donor_pool = DonorPool(SCENE_LABELS, config.transplants.donors_per_scene_per_label,
                               config.transplants.pool_scenes)
    # Collisions are counted, not ranked: their sideways budget already shapes them (see LateralBalance).
    balance = (LateralBalance(SCENE_LABELS, ranked=[label for label in SCENE_LABELS if label != RiskLabel.COLLISION])
               if ds.balance_lateral_offsets and not ds.logged_only else None)
    return remaining, donor_pool, balance


def _past_patience(unit: _Unit, remaining: dict, config: SynthConfig) -> dict:
    """Budgets a unit stops keeping after their patience: too few transplanted twins come (a small or uniform
    scene source), so drawn paths fill the rest; too few single-flag candidates, so samples with several
    flags do."""
    for prefix, patience, stat in ((DRAWN, config.transplants.patience_scenes, "transplant_patience_reached"),
                                   (MULTI_FLAG, config.dataset.single_flag_patience_scenes,
                                    "single_flag_patience_reached")):
        if unit.stats["scenes_used"] >= patience and any(k.startswith(prefix) for k in remaining):
            remaining = {k: v for k, v in remaining.items() if not k.startswith(prefix)}
            unit.stats[stat] = {"scenes": unit.stats["scenes_used"]}
    return remaining


def _usable_scenes(read: list, source, config: SynthConfig, unit: _Unit):
    """The batch's readable scenes (``read``: :class:`ScenePrefetch` items) with their preparation, front-view
    setting and camera image: (scenes, metas, prepared, fronts, images); each scene left out is an error record
    of the unit. Scenes without a camera get the standard one where ``front_view.virtual_camera`` asks for it."""
    ds = config.dataset
    scenes, metas, prepared, fronts, images = [], [], [], [], []
    for item in read:
        if isinstance(item, dict):
            unit.errors.append(item)
            continue
        scene, meta, scene_prepared = item
        scene = with_front_camera(scene, config.front_view)
        front, image_path = bool(np.asarray(scene.camera.present)), None
        if front and meta.camera_image_path:
            root = Path(source.image_root or ".")
            try:  # the scene file's path may not leave the image root
                candidate = resolve_inside(root, meta.camera_image_path, what="camera_image_path",
                                           where=f"scene {meta.scene_id}")
            except UnsafePathError as exc:
                unit.errors.append({"scene_id": meta.scene_id, "reason": "scene invalid", "error": str(exc)})
                continue
            if candidate.is_file():
                image_path = str(candidate)
            elif ds.missing_camera_image == "synthetic":
                pass    # no photo: the view is synthesised from the map through the scene's own camera
            elif ds.missing_camera_image == "skip":
                unit.errors.append({"scene_id": meta.scene_id, "reason": "camera image missing",
                                    "error": f"{candidate}: no such file (dataset.missing_camera_image=skip)"})
                continue
            else:
                front = False
                unit.errors.append({"scene_id": meta.scene_id, "reason": "camera image missing, no front view",
                                    "error": f"{candidate}: no such file"})
        scenes.append(scene)
        metas.append(meta)
        prepared.append(scene_prepared)
        fronts.append(front)
        images.append(image_path)
    return scenes, metas, prepared, fronts, images


def _simulate(scenes, metas, scenes_prepared, config: SynthConfig, donor_pool, unit: _Unit, devices):
    """Synthesis and the transplanted twins on one batch (``scenes_prepared``: each scene's ``prepare_scene``
    fields); the unit's counts updated. Returns the stacked scenes, their preparation, the batch, and its rows
    with each row's donor label and donor."""
    ds = config.dataset
    batch_scenes = stack_scenes(scenes)
    prepared = assemble_prepared(batch_scenes, scenes_prepared, config.simulator)
    # The simulator's public entry point, as `drivemrp simulate` calls it (devices: --all-devices).
    batch = synthesize(batch_scenes, config.simulator, config.rules, seed=config.seed,
                       scene_ids=[m.scene_id for m in metas], devices=devices, pad_to=ds.scenes_per_batch,
                       logged_only=ds.logged_only, prepared=prepared)
    arrays, donor_label, donors = _with_transplants(batch, batch_scenes, prepared, metas, donor_pool, config, unit)
    unit.stats["scenes_used"] += len(scenes)
    _add(unit.stats["generated"], batch.stats["generated"])
    _add(unit.stats["kept_by_rules"], batch.stats["kept"])
    _add(unit.stats["dropped"], batch.stats["dropped"])
    _add(unit.stats["logged_future"], batch.stats.get("logged_future", {}))
    # Every logged drive's verdict, kept or not (the kept ones are also samples).
    unit.logged_verdicts.extend(v for v in batch.stats.get("logged_verdicts", []) if v is not None)
    return batch_scenes, prepared, batch, arrays, donor_label, donors


def _choose(metas, batch, arrays, donor_label, donors, foreseen: dict, remaining: dict, balance, config: SynthConfig,
            unit: _Unit) -> list:
    """Each scene's samples as the quotas and budgets allow: ``(scene k, meta, rows, sample ids)`` per scene."""
    ds = config.dataset
    scene_index = arrays["scene_index"]
    picks = []
    for k, meta in enumerate(metas):
        if batch.scene_skip_reasons[k] is not None:
            unit.errors.append({"scene_id": meta.scene_id, "reason": f"simulator skipped: {batch.scene_skip_reasons[k]}"})
            continue
        rows = np.flatnonzero(scene_index == k)
        if foreseen:   # dataset.foreseeability=only: the rows whose label a picture of t0 can foresee
            rows = rows[np.array([foreseen[r] for r in rows], int) == arrays["label"][rows]]
        if ds.logged_only:
            chosen, rejected = [int(r) for r in rows[:max(remaining["logged"], 0)]], {}
            remaining["logged"] -= len(chosen)
        else:
            chosen, rejected = select_scene_samples(arrays, rows, remaining, ds.max_samples_per_scene_per_label,
                                                    donor_label, config.transplants.max_per_scene_per_label, balance)
        _add(unit.stats["selection_rejected"], rejected)
        if not chosen:
            continue
        names = [sample_id(meta.scene_id, LABELS_IN_ORDER[int(arrays["label"][r])], int(arrays["candidate_index"][r]))
                 for r in chosen]
        for r in chosen:
            if donors[r] is not None:
                unit.stats["transplanted_samples"][f"{LABELS_IN_ORDER[donors[r].label]} -> "
                                                   f"{LABELS_IN_ORDER[int(arrays['label'][r])]}"] += 1
        picks.append((k, meta, chosen, names))
    return picks


def _draw_unit(unit: _Unit, source, config: SynthConfig, pool, progress: _Progress, max_outstanding: int,
               outstanding: deque, num_units: int, devices=None, scenes_ahead: int = 1, shared=None) -> None:
    """Simulate the unit's scenes batch by batch (read and prepared in ``pool``, ``scenes_ahead`` batches ahead;
    ``shared``: the pool's :class:`~drivemrp.render.scene_prefetch.PrefetchShared`) and queue their render tasks."""
    ds = config.dataset
    remaining, donor_pool, balance = _unit_budgets(unit, config)
    indices = source.unit_scene_indices(unit.index, num_units, ds.max_scenes_per_unit)
    prefetch = ScenePrefetch(pool, indices, ds.scenes_per_batch, unit=unit.index, ahead=scenes_ahead, shared=shared)
    try:
        remaining = _draw_batches(unit, prefetch, remaining, donor_pool, balance, source, config, pool, progress,
                                  max_outstanding, outstanding, devices)
    finally:
        prefetch.close()
    unit.stats["shortfall"] = {k: v for k, v in remaining.items() if v > 0 and not _is_budget(k)}
    unit.done_drawing = True


def _likely_more_batches(remaining: dict, last_yield: dict | None) -> bool:
    """Whether the unit will probably want a batch after the one it takes now: some quota left is more than the
    previous batch filled of it (a guess: it only decides whether the workers read ahead, never what is drawn)."""
    if last_yield is None:
        return True
    return any(v > last_yield.get(k, 0) for k, v in remaining.items() if not _is_budget(k) and v > 0)


def _draw_batches(unit: _Unit, prefetch: ScenePrefetch, remaining: dict, donor_pool, balance, source,
                  config: SynthConfig, pool, progress: _Progress, max_outstanding: int, outstanding: deque,
                  devices) -> dict:
    """The loop of :func:`_draw_unit`: batches until the unit's quotas are filled or its scenes used up;
    returns what is left of ``remaining``."""
    ds = config.dataset
    last_yield = None   # per quota key, what the previous batch filled
    while any(v > 0 for k, v in remaining.items() if not _is_budget(k)):
        remaining = _past_patience(unit, remaining, config)
        read = prefetch.next_batch(read_ahead=_likely_more_batches(remaining, last_yield))
        if not read:
            break
        scenes, metas, scenes_prepared, fronts, images = _usable_scenes(read, source, config, unit)
        if not scenes:
            continue
        batch_scenes, prepared, batch, arrays, donor_label, donors = _simulate(scenes, metas, scenes_prepared, config,
                                                                              donor_pool, unit, devices)
        # dataset.foreseeability: every row's label at constant velocity where only the rows it keeps may be
        # chosen, the chosen rows' alone (after the selection) where it is only recorded.
        only_foreseeable = ds.foreseeability == "only" and not ds.logged_only
        foreseen = (_labels_at_constant_velocity(batch_scenes, prepared, arrays, np.arange(len(arrays["label"])),
                                                 batch.future_time_s, config) if only_foreseeable else {})
        before = dict(remaining)
        picks = _choose(metas, batch, arrays, donor_label, donors, foreseen, remaining, balance, config, unit)
        last_yield = {k: before[k] - remaining.get(k, 0) for k in before if not _is_budget(k)}
        if ds.foreseeability == "record":
            foreseen = _labels_at_constant_velocity(batch_scenes, prepared, arrays,
                                                    np.array([r for p in picks for r in p[2]], int),
                                                    batch.future_time_s, config)
        for k, meta, chosen, names in picks:
            task = SceneTask(scene=index_scene(batch_scenes, k), meta=meta,
                             split=split_for_log(meta.log_name or meta.scene_id, config.seed, ds.split_ratios),
                             sample_ids=names, samples=[SynthSample.from_arrays(arrays, r) for r in chosen],
                             donors=[donors[r] for r in chosen],
                             labels_at_constant_velocity=[foreseen[r] for r in chosen] if foreseen else None,
                             future_time_s=batch.future_time_s, front_view=fronts[k], image_path=images[k])
            while len(outstanding) >= max_outstanding:
                outstanding.popleft().wait()
            result = pool.apply_async(render_scene_task, (task,),
                                      callback=lambda r: progress.add(sum(1 for x in r if "id" in x)))
            unit.pending.append(result)
            outstanding.append(result)
    return remaining


def _finish_unit(out_dir: Path, unit: _Unit, fingerprint: str) -> dict:
    record = unit_record(out_dir, unit, fingerprint)
    atomic_write_text(unit_path(out_dir, unit.index), json.dumps(record, sort_keys=True))
    return record


def unit_record(out_dir: Path, unit: _Unit, fingerprint: str) -> dict:
    """``units/unit-NNNNN.json``'s content once every render task of the unit is done."""
    samples, errors = [], list(unit.errors)
    for result in unit.pending:
        try:
            parts = result.get()
        except OSError as exc:
            raise DriveMRPError(f"{out_dir}: cannot write samples ({exc.strerror or exc}); the folders written so "
                                f"far are whole, rerun to resume") from None
        for item in parts:
            (samples if "id" in item else errors).append(item)
    samples.sort(key=lambda s: s["id"])
    stats = {k: dict(sorted(v.items())) if isinstance(v, Counter) else v for k, v in unit.stats.items()}
    return {"unit": unit.index, "fingerprint": fingerprint, "quota": unit.quota, "samples": samples,
            "errors": errors, "stats": stats, "logged_verdicts": unit.logged_verdicts}


class _Done:
    """An already-finished render task, with the ``AsyncResult`` methods ``_draw_unit`` uses."""

    def __init__(self, value):
        self.value = value

    def get(self):
        return self.value

    def ready(self) -> bool:
        return True

    def wait(self) -> None:
        return None


class InlinePool:
    """Runs render tasks at once in this process (a Ray unit task is one process: simulate, then render)."""

    def apply_async(self, func, args, callback=None):
        value = func(*args)
        if callback is not None:
            callback(value)
        return _Done(value)


def simulate_and_render_unit(unit_index: int, quota: dict, config: SynthConfig, source, num_units: int,
                             out_dir: Path, fingerprint: str) -> dict:
    """One whole work unit in this process (simulation and rendering; sample folders into ``out_dir``); returns
    its record, the same as the one-machine run's (the unit file is left to the caller)."""
    init_synth_worker(config, str(out_dir), source)
    unit = _Unit(unit_index, quota)
    # Nothing ahead: an inline pool would read and prepare scenes the unit may never use.
    _draw_unit(unit, source, config, InlinePool(), _Progress(0, False), 1, deque(), num_units, scenes_ahead=0)
    return unit_record(out_dir, unit, fingerprint)


def run_synth(config: SynthConfig, out_dir: str | Path, source, *, shard_index: int = 0, num_shards: int = 1,
              progress: bool = True, devices=None, ray=None) -> dict:
    """Make (or resume) the dataset in ``out_dir``; returns the summary printed at the end.

    ``ray``: a :class:`drivemrp.render.ray_synth.RayOptions` to run the units as Ray tasks (same bytes)."""
    if not 0 <= shard_index < num_shards:
        raise DriveMRPError(f"--shard-index {shard_index} must be in [0, --num-shards {num_shards})")
    if ray is not None:   # reach the cluster before any folder is made or any bar is drawn
        from drivemrp.ray_tasks import connect

        connect(ray)
    out_dir = Path(out_dir)
    with run_folder_lock(out_dir):
        return _run_synth_in(config, out_dir, source, shard_index=shard_index, num_shards=num_shards,
                             progress=progress, devices=devices, ray=ray)


def _run_synth_in(config: SynthConfig, out_dir: Path, source, *, shard_index: int, num_shards: int, progress: bool,
                  devices, ray) -> dict:
    """:func:`run_synth` in a folder this run holds."""
    ds = config.dataset
    source_desc = source.describe()
    fingerprint = config_fingerprint(config, source_desc)
    num_units = effective_work_units(config, source)
    run = {"fingerprint": fingerprint, "config": config_to_dict(config), "source": source_desc,
           "shard_index": shard_index, "num_shards": num_shards, "code_version": __version__,
           "work_units": num_units}
    prepare_out_dir(out_dir, run)
    quotas = label_quotas(ds.num_samples, ds.label_shares())
    my_units = [u for u in range(num_units) if u % num_shards == shard_index]
    records, todo = {}, []
    for u in my_units:
        record = load_unit(out_dir, u, fingerprint)
        if record is not None:
            records[u] = record
        else:
            todo.append(u)
    total = sum(sum(unit_quotas(quotas, u, num_units).values()) for u in my_units)
    start = time.perf_counter()
    bar = _Progress(total, progress)
    bar.add(sum(len(r["samples"]) for r in records.values()))
    workers = config.workers or os.cpu_count() or 1
    if todo and ray is not None:
        from drivemrp.render.ray_synth import run_units_on_ray

        bar.bar.close()
        records.update(run_units_on_ray(ray, out_dir, todo, {u: unit_quotas(quotas, u, num_units) for u in todo},
                                        config, source, num_units, fingerprint, progress=progress,
                                        samples_done=sum(len(r["samples"]) for r in records.values()), total=total))
        todo_local = []
    else:
        todo_local = todo
    if todo_local:
        context = worker_context(SYNTH_WORKER_MODULES)
        # Two batches of raster slots: the one being simulated and the one read ahead.
        shared = prefetch_shared(context, config.simulator, 2 * config.dataset.scenes_per_batch)
        with context.Pool(workers, initializer=init_synth_worker,
                          initargs=(config, str(out_dir), source, shared)) as pool:
            outstanding: deque = deque()
            drawn: deque = deque()
            for u in todo_local:
                unit = _Unit(u, unit_quotas(quotas, u, num_units))
                _draw_unit(unit, source, config, pool, bar, 16 * workers, outstanding, num_units, devices,
                           shared=shared)
                drawn.append(unit)
                while drawn and all(r.ready() for r in drawn[0].pending):
                    finished = drawn.popleft()
                    records[finished.index] = _finish_unit(out_dir, finished, fingerprint)
            while drawn:
                finished = drawn.popleft()
                records[finished.index] = _finish_unit(out_dir, finished, fingerprint)
            pool.close()
            pool.join()
    bar.bar.close()
    seconds = time.perf_counter() - start
    summary = assemble_dataset(out_dir, [records[u] for u in sorted(records)], run,
                               complete=len(records) == num_units)
    written_now = summary["num_samples"] - sum(len(r["samples"]) for u, r in records.items() if u not in todo)
    summary.update(seconds=round(seconds, 2), samples_written_now=written_now,
                   samples_per_s=round(written_now / seconds, 1) if seconds > 0 else 0.0)
    return summary


