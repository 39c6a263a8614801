"""No function over 80 lines: a reader should see a function whole. The functions still over it are listed
here by name (each to be cut into named steps); a new one fails the test, and so does a listed one that has
been cut (so the list only shrinks)."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SOURCE_FOLDERS = ("drivemrp", "sim", "render", "vlm", "eval", "review", "experiments")
MAX_LINES = 80
STILL_LONG = {
    "experiments/learnability_bench.py:run_learnability",
}


def long_functions(source: str, name: str, max_lines: int = MAX_LINES) -> set[str]:
    tree = ast.parse(source)
    return {f"{name}:{node.name}" for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > max_lines}


def test_no_new_function_over_80_lines():
    found = set()
    for folder in SOURCE_FOLDERS:
        for path in (REPO / folder).rglob("*.py"):
            found |= long_functions(path.read_text(encoding="utf-8"), str(path.relative_to(REPO)))
    assert found - STILL_LONG == set(), "over 80 lines; cut into named steps"
    assert STILL_LONG - found == set(), "now short: take it off STILL_LONG"


def test_the_counter_sees_a_long_function():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    assert long_functions(f"def f():\n{body}\n", "m.py") == {"m.py:f"}
    assert long_functions("def g():\n    return 1\n", "m.py") == set()
