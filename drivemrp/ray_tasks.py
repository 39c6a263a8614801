"""Ray for every job that runs work units (``synth``, ``scenes generate``, ``scenes export``): the options,
joining or starting the cluster, and mapping one function over independent units (bounded in flight,
retried when a worker dies, results in completion order).

Ray is imported only here and only when ``--ray`` is given; without it the jobs run on local processes
as before (a test checks that a run without ``--ray`` never imports Ray).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence

from drivemrp.errors import DriveMRPError

OUTPUT_MODES = ("shared", "driver")


@dataclasses.dataclass(frozen=True)
class RayOptions:
    address: str | None = None        # None: start a local Ray; "auto": join the running cluster; or host:port
    output: str = "shared"            # shared | driver (render/ray_synth.py says what each means)
    cpus_per_unit: float = 1.0
    gpus_per_unit: float = 0.0        # > 0: each unit task gets a GPU share (the JAX kernel runs there)
    max_in_flight: int = 0            # 0: twice the cluster's CPUs / cpus_per_unit
    max_retries: int = 3              # a task whose worker dies is run again up to this many times
    local_cpus: int | None = None     # the size of a local Ray started here (None: every core)

    def __post_init__(self):
        if self.output not in OUTPUT_MODES:
            raise DriveMRPError(f"--ray-output {self.output!r}: expected one of {', '.join(OUTPUT_MODES)}")


def import_ray():
    try:
        import ray
    except ImportError:
        raise DriveMRPError("--ray: Ray is not installed; install the extra: pip install -e '.[ray]'") from None
    return ray


# The client preface of HTTP/2 (RFC 9113, 3.4); a gRPC server (Ray's GCS is one) answers with a SETTINGS frame.
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
_HTTP2_SETTINGS_FRAME = 0x4


def probe_address(address: str, timeout_s: float = 5.0) -> None:
    """Check ``HOST:PORT`` before Ray does, since Ray retries a head it cannot talk to for minutes: the port in
    range, a TCP connection, and an HTTP/2 answer (the GCS speaks gRPC; any other service is refused here)."""
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise DriveMRPError(f"--ray {address}: expected HOST:PORT (or 'auto', or nothing for a local Ray)")
    if not 1 <= int(port) <= 65535:
        raise DriveMRPError(f"--ray {address}: port {port} is not a TCP port (expected 1-65535)")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s) as connection:
            connection.sendall(_HTTP2_PREFACE)
            head = connection.recv(9)   # a frame header: length (3 bytes), type, flags, stream id
    except (TimeoutError, socket.timeout):
        head = b""
    except OSError as exc:
        raise DriveMRPError(f"--ray {address}: cannot reach the Ray cluster ({exc.strerror or exc}); is "
                            f"'ray start --head' running there?") from None
    if len(head) < 4 or head[3] != _HTTP2_SETTINGS_FRAME:
        raise DriveMRPError(f"--ray {address}: something listens there but it is not a Ray head (no gRPC "
                            f"answer within {timeout_s:g} s); give the port 'ray start --head' printed")


def connect(options: RayOptions):
    """Join (or start) the cluster; a one-line error when it cannot be reached or lacks what a unit asks for."""
    ray = import_ray()
    if not ray.is_initialized():
        if options.address not in (None, "auto"):
            probe_address(options.address)
        where = options.address or "a local Ray"
        try:
            ray.init(address=options.address, num_cpus=options.local_cpus if options.address is None else None,
                     include_dashboard=False, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise DriveMRPError(f"--ray {where}: cannot reach the Ray cluster ({first[:200]})") from None
    resources = ray.cluster_resources()
    for name, need in (("CPU", options.cpus_per_unit), ("GPU", options.gpus_per_unit)):
        if need > 0 and resources.get(name, 0.0) < need:
            raise DriveMRPError(f"--ray: the cluster has {resources.get(name, 0.0):g} {name}, a unit asks for "
                                f"{need:g} (--ray-{name.lower()}s-per-unit)")
    return ray


def result_of(ray, ref, options: RayOptions, what: str):
    """``ray.get(ref)``; a DriveMRPError inside the task is raised as itself, a lost worker is one line."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, DriveMRPError):
            raise cause from None
        raise
    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
        raise DriveMRPError(f"--ray: {what} lost its worker {options.max_retries + 1} times "
                            f"({type(exc).__name__}); rerun to resume") from None


def ray_map_unordered(func: Callable, jobs: Sequence, options, *, unpack: bool = False) -> Iterator:
    """``func(job)`` (or ``func(*job)``) for every job on the cluster ``options`` names (a RayOptions);
    yields the results as they finish. A DriveMRPError inside a task is raised here as itself."""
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
            yield result_of(ray, ref, options, "a unit")


def _call(func, job, unpack):
    return func(*job) if unpack else func(job)
