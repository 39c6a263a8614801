"""A warm process that runs pytest for cosmic-ray's test command, one fork per request.

Each mutant is a fresh ``pytest`` run over the mutated tree. Starting Python with JAX, scikit-learn,
pyarrow and the rest costs about 6 s on this project's 2-core machine, more than most targeted test
runs; this server imports them once and forks a child per request, so a mutant costs only its tests.

Safe to fork: the server imports libraries only. Nothing here starts a JAX backend (XLA's thread
pools would not survive a fork) or imports ``drivemrp`` (each child must import the mutated source
from disk). Children never read or write bytecode caches of the project (``sys.pycache_prefix`` points
at an empty folder per child), since cosmic-ray may rewrite a file twice within a second, which a
``.pyc`` timestamp cannot tell apart.

Protocol (Unix socket): the client sends one JSON line ``{"tree": ..., "import_root": ..., "args": [...pytest
args...]}`` and reads one
JSON line ``{"exit_code": N}``. If the client goes away (cosmic-ray's timeout killed it) the child's
process group is killed.

Usage: python scripts/mutation/fork_server.py SOCKET
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import sys
import tempfile

PRELOADED = ("numpy", "scipy.spatial", "scipy.interpolate", "scipy.signal", "jax", "jax.numpy", "shapely",
             "cv2", "yaml", "tqdm", "hypothesis", "pytest", "_pytest", "sklearn.metrics", "rouge_score.rouge_scorer",
             "pyarrow", "pyarrow.feather", "pyogrio", "pyproj", "PIL.Image")


def _preload() -> None:
    import importlib

    for name in PRELOADED:
        try:
            importlib.import_module(name)
        except ImportError:
            pass  # a group the project was installed without: its tests import it themselves (and skip)


def _run_child(args: list[str], tree: str, import_root: str, log_path: str) -> None:
    """In the forked child: a fresh pytest over ``tree``; never returns."""
    try:
        os.setpgid(0, 0)
        log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(log, 1)
        os.dup2(log, 2)
        sys.pycache_prefix = tempfile.mkdtemp(prefix="drivemrp-mutant-pyc-")
        sys.dont_write_bytecode = True
        os.chdir(tree)
        os.environ["PYTHONPATH"] = import_root     # subprocesses a test starts import the copy too
        # The package from the import root, before pytest puts the tree's root (whose drivemrp/ lacks the
        # stage folders, mapped by pyproject.toml) first on sys.path: the stages then resolve to the copy.
        sys.path.insert(0, import_root)
        import drivemrp

        if not drivemrp.__file__.startswith(import_root):
            raise RuntimeError(f"drivemrp imported from {drivemrp.__file__}, not from {import_root}")
        import pytest

        code = int(pytest.main(["-p", "no:cacheprovider", *args]))
    except BaseException:  # noqa: BLE001 - any failure of the child is a failed test run
        import traceback

        traceback.print_exc()
        code = 3
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _serve_one(connection: socket.socket, log_path: str) -> None:
    request = b""
    while not request.endswith(b"\n"):
        chunk = connection.recv(65536)
        if not chunk:
            return
        request += chunk
    request = json.loads(request)
    args, tree, import_root = request["args"], request["tree"], request["import_root"]
    pid = os.fork()
    if pid == 0:
        connection.close()
        _run_child(args, tree, import_root, log_path)
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            connection.sendall((json.dumps({"exit_code": code}) + "\n").encode())
            return
        readable, _, _ = select.select([connection], [], [], 0.05)
        if readable and not connection.recv(1, socket.MSG_PEEK):
            # The client is gone (cosmic-ray's timeout): stop the test run and everything it started.
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)
            return


def main(argv: list[str]) -> int:
    (socket_path,) = argv
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    _preload()
    log_path = os.path.join(os.path.dirname(socket_path), "last-test-run.log")
    if os.path.exists(socket_path):
        os.unlink(socket_path)
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(socket_path)
    server.listen(4)
    print("ready", flush=True)
    while True:
        connection, _ = server.accept()
        with connection:
            _serve_one(connection, log_path)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
