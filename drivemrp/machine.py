"""What machine a benchmark ran on, for the figures it prints."""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe_machine() -> dict:
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def print_bench_report(result: dict, lines: list[str], *, as_json: bool, note: str = "") -> int:
    """Print the machine, the figure lines and, with ``as_json``, ``result`` as one JSON line; exit code 0."""
    import json

    machine = result["machine"]
    print(f"machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}{note}")
    for line in lines:
        print(line)
    if as_json:
        print(json.dumps(result))
    return 0
