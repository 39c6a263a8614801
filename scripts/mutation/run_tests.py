"""cosmic-ray's test command: ask the warm fork server to run pytest on the mutated tree.

Exits with pytest's exit code (0: the mutant survived), printing the end of the run's output. Kept to
the standard library, so a mutant costs a bare interpreter start here and the tests in the server.

Usage: python scripts/mutation/run_tests.py SOCKET TREE IMPORT_ROOT PYTEST_ARGS...
"""

from __future__ import annotations

import json
import os
import socket
import sys


def main(argv: list[str]) -> int:
    socket_path, tree, import_root, args = argv[0], argv[1], argv[2], argv[3:]
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
        connection.connect(socket_path)
        connection.sendall((json.dumps({"tree": tree, "import_root": import_root, "args": args}) + "\n").encode())
        reply = b""
        while not reply.endswith(b"\n"):
            chunk = connection.recv(65536)
            if not chunk:
                print("fork server closed the connection without an answer", file=sys.stderr)
                return 4
            reply += chunk
    log_path = os.path.join(os.path.dirname(socket_path), "last-test-run.log")
    try:
        with open(log_path, errors="replace") as log:
            print(log.read()[-3000:])
    except OSError:
        pass
    return int(json.loads(reply)["exit_code"])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
