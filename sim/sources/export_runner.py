"""Run a per-log export function over many logs: one process per core, a progress bar, results in log order.

Shared by the nuPlan and AV2 exporters. ``export_one(*args)`` must be a module-level
function (it is pickled to the workers) that returns the per-log result dict of
:mod:`drivemrp.sim.sources.export_summary` and never raises for a bad log.
"""

from __future__ import annotations

import os
from typing import Callable, Sequence

from drivemrp.worker_processes import worker_context


def _indexed(item: tuple) -> tuple[int, dict]:
    index, export_one, job = item
    return index, export_one(*job)


def run_over_logs(export_one: Callable[..., dict], jobs: Sequence[tuple], *, workers: int | None,
                  progress: bool, ray=None) -> list[dict]:
    """``export_one(*job)`` for every job; ``workers`` processes (default one per core, 1 = in this process), or
    Ray tasks with ``ray`` (a RayOptions; the logs and the output folder must be seen by every node)."""
    from tqdm import tqdm

    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    results = []
    with tqdm(total=len(jobs), unit="log", desc="export", disable=not progress, dynamic_ncols=True) as bar:
        if ray is not None and jobs:
            from drivemrp.ray_tasks import ray_map_unordered

            by_index = {}
            for index, result in ray_map_unordered(_indexed, [(i, export_one, job) for i, job in enumerate(jobs)],
                                                   ray):
                by_index[index] = result
                bar.update(1)
            results = [by_index[i] for i in range(len(jobs))]
        elif workers == 1:
            for job in jobs:
                results.append(export_one(*job))
                bar.update(1)
        else:
            with worker_context([export_one.__module__]).Pool(workers) as pool:
                pending = [pool.apply_async(export_one, job) for job in jobs]
                for item in pending:
                    results.append(item.get())
                    bar.update(1)
    return results
