"""No function over 80 lines: a reader should see a function whole (cut a longer one into named steps)."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SOURCE_FOLDERS = ("drivemrp", "sim", "render", "vlm", "eval", "review", "experiments")
MAX_LINES = 80


def long_functions(source: str, name: str, max_lines: int = MAX_LINES) -> set[str]:
    tree = ast.parse(source)
    return {f"{name}:{node.name}" for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > max_lines}


def test_no_function_over_80_lines():
    found = set()
    for folder in SOURCE_FOLDERS:
        for path in (REPO / folder).rglob("*.py"):
            found |= long_functions(path.read_text(encoding="utf-8"), str(path.relative_to(REPO)))
    assert found == set(), "over 80 lines; cut into named steps"


def test_the_counter_sees_a_long_function():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    assert long_functions(f"def f():\n{body}\n", "m.py") == {"m.py:f"}
    assert long_functions("def g():\n    return 1\n", "m.py") == set()
