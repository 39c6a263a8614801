"""No test trains for a wall-clock budget: what a test checks must not depend on how fast or how busy the machine
is. Training in tests takes a step budget (``steps=``, ``--steps``, ``--probe-steps``, ``optim.max_steps``); a
time budget (``minutes=``, ``--minutes``) reaches a different point of training on a loaded machine."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent.parent
TIME_BUDGET_KEYWORDS = {"minutes", "budget_minutes", "budget_s", "seconds"}
TIME_BUDGET_FLAGS = {"--minutes"}


def wall_clock_budgets(source: str) -> list[tuple[int, str]]:
    """(line, what) of every call in ``source`` given a time budget: a keyword such as ``minutes=`` or a
    command-line flag such as ``"--minutes"`` among its arguments."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        for keyword in node.keywords:
            if keyword.arg in TIME_BUDGET_KEYWORDS:
                found.append((node.lineno, f"{keyword.arg}="))
        for argument in ast.walk(node):
            if isinstance(argument, ast.Constant) and argument.value in TIME_BUDGET_FLAGS:
                found.append((argument.lineno, argument.value))
    return sorted(set(found))


def test_the_checker_finds_time_budgets_in_every_form():
    assert wall_clock_budgets("run_pixel_probe(x, y, minutes=0.08)") == [(1, "minutes=")]
    assert wall_clock_budgets('main(["bench", "learnability", "--minutes", "0.1"])') == [(1, "--minutes")]
    assert wall_clock_budgets('args = ["audit", "--minutes", "1"]\nmain(args)') == []   # only call arguments
    assert wall_clock_budgets('main(["bench", "learnability", "--steps", "6"])') == []
    assert wall_clock_budgets("run_pixel_probe(x, y, steps=60)") == []


@pytest.mark.parametrize("path", sorted(TESTS.rglob("test_*.py")), ids=lambda p: str(p.relative_to(TESTS)))
def test_no_test_trains_for_a_wall_clock_budget(path):
    if path == Path(__file__).resolve():
        return   # its own examples above
    found = wall_clock_budgets(path.read_text(encoding="utf-8"))
    assert not found, (f"{path.relative_to(TESTS.parent)}: a wall-clock training budget at "
                       + ", ".join(f"line {line} ({what})" for line, what in found)
                       + "; give a step budget instead (steps=, --steps, --probe-steps, optim.max_steps)")
