"""Work units as Ray tasks for the jobs that map one function over independent units (``scenes generate``,
``scenes export``): bounded in flight, retried when a worker dies, results in completion order.

Ray is imported only here and only when ``--ray`` is given; without it the jobs run on local processes
as before (a test checks that a run without ``--ray`` never imports Ray).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

from drivemrp.errors import DriveMRPError


def ray_map_unordered(func: Callable, jobs: Sequence, options, *, unpack: bool = False) -> Iterator:
    """``func(job)`` (or ``func(*job)``) for every job on the cluster ``options`` names (a RayOptions);
    yields the results as they finish. A DriveMRPError inside a task is raised here as itself."""
    from drivemrp.render.ray_synth import connect

    ray = connect(options)
    remote = ray.remote(num_cpus=options.cpus_per_unit, num_gpus=options.gpus_per_unit or None,
                        max_retries=options.max_retries, retry_exceptions=False)(_call)
    cpus = max(1.0, ray.cluster_resources().get("CPU", 1.0))
    limit = options.max_in_flight or max(1, int(2 * cpus / options.cpus_per_unit))
    function_ref = ray.put(func)
    waiting, in_flight = list(jobs), set()
    while waiting or in_flight:
        while waiting and len(in_flight) < limit:
            in_flight.add(remote.remote(function_ref, waiting.pop(0), unpack))
        done, _ = ray.wait(list(in_flight), num_returns=1)
        for ref in done:
            in_flight.discard(ref)
            try:
                yield ray.get(ref)
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                if isinstance(cause, DriveMRPError):
                    raise cause from None
                raise
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
                raise DriveMRPError(f"--ray: a unit lost its worker {options.max_retries + 1} times "
                                    f"({type(exc).__name__}); rerun to resume") from None


def _call(func, job, unpack):
    return func(*job) if unpack else func(job)
