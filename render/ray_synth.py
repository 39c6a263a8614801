"""``drivemrp synth --ray``: the run's work units as Ray tasks, with the one-machine run's bytes.

Each unit is one task that simulates its scenes and renders its samples in one worker process
(:func:`drivemrp.render.synth_job.simulate_and_render_unit`); the driver schedules the units (a bounded
number in flight), shows progress over units and samples, and writes each finished unit's record as the
local run does. A unit is a pure function of (config, seed, unit index), so a task that Ray retries
after its worker died gives the same samples, and the dataset equals the one-machine run byte for byte.

Two output modes:

- ``shared``: every node sees the output folder (NFS, a mounted bucket); tasks write their atomic sample
  folders there directly and return only the unit's record.
- ``driver``: no shared file system; tasks render into a private temporary folder and return the sample
  files with the record; the driver writes them (each sample folder atomically).

Inputs: procedural scenes are made inside the task; scene files (``--source scenes DIR``) and camera
images must be readable at the same path on every node.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from drivemrp.atomic_io import atomic_directory, atomic_write_text
from drivemrp.ray_tasks import RayOptions, connect, result_of

def _unit_task(unit_index, quota, config, source, num_units, fingerprint, shared_out):
    """Runs on a Ray worker: one whole unit. Returns {"record"} (shared) or {"record", "files"} (driver)."""
    from drivemrp.render.synth_job import simulate_and_render_unit

    if shared_out is not None:
        return {"record": simulate_and_render_unit(unit_index, quota, config, source, num_units, Path(shared_out),
                                                   fingerprint)}
    with tempfile.TemporaryDirectory(prefix="drivemrp-unit-") as tmp:
        root = Path(tmp)
        record = simulate_and_render_unit(unit_index, quota, config, source, num_units, root, fingerprint)
        files = {str(path.relative_to(root)): path.read_bytes() for path in sorted(root.rglob("*"))
                 if path.is_file() and not any(part.startswith(".tmp-") for part in path.relative_to(root).parts)}
    return {"record": record, "files": files}


def write_returned_samples(out_dir: Path, files: dict[str, bytes]) -> None:
    """The driver's side of ``driver`` mode: each sample folder written atomically (kept if already whole)."""
    from drivemrp.dataset_format import TRAJECTORY_FILE

    folders: dict[str, dict[str, bytes]] = {}
    for relative, data in files.items():
        folder, _, name = relative.rpartition("/")
        folders.setdefault(folder, {})[name] = data
    for folder, contents in folders.items():
        target = out_dir / folder
        if target.is_dir():
            if all((target / name).is_file() and (target / name).read_bytes() == data
                   for name, data in contents.items()):
                continue
            shutil.rmtree(target)
        if TRAJECTORY_FILE not in contents:
            continue
        with atomic_directory(target) as tmp:
            for name, data in contents.items():
                (tmp / name).write_bytes(data)


def run_units_on_ray(options: RayOptions, out_dir: Path, todo: list[int], quotas: dict[int, dict], config, source,
                     num_units: int, fingerprint: str, *, progress: bool, samples_done: int, total: int) -> dict:
    """Run the ``todo`` units as Ray tasks; returns their records (each also written to ``units/``)."""
    import json

    from tqdm import tqdm

    from drivemrp.render.run_folder import unit_path

    ray = connect(options)
    task = ray.remote(num_cpus=options.cpus_per_unit, num_gpus=options.gpus_per_unit or None,
                      max_retries=options.max_retries, retry_exceptions=False)(_unit_task)
    config_ref, source_ref = ray.put(config), ray.put(source)
    cpus = max(1.0, ray.cluster_resources().get("CPU", 1.0))
    limit = options.max_in_flight or max(1, int(2 * cpus / options.cpus_per_unit))
    shared_out = str(out_dir.resolve()) if options.output == "shared" else None
    records, waiting, in_flight = {}, list(todo), {}
    bar = tqdm(total=total, initial=samples_done, unit="sample", desc="synth (ray)", disable=not progress,
               dynamic_ncols=True, smoothing=0.05)
    try:
        while waiting or in_flight:
            while waiting and len(in_flight) < limit:
                unit = waiting.pop(0)
                ref = task.remote(unit, quotas[unit], config_ref, source_ref, num_units, fingerprint, shared_out)
                in_flight[ref] = unit
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                unit = in_flight.pop(ref)
                result = result_of(ray, ref, options, f"unit {unit}")
                if "files" in result:
                    write_returned_samples(out_dir, result["files"])
                record = result["record"]
                atomic_write_text(unit_path(out_dir, unit), json.dumps(record, sort_keys=True))
                records[unit] = record
                bar.update(len(record["samples"]))
                bar.set_postfix_str(f"units {len(records)}/{len(todo)}")
    finally:
        bar.close()
    return records
