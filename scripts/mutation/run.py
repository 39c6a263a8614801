"""Mutation testing of the rules, the metric and the readers with cosmic-ray (scripts/test.sh --mutation).

For each target of ``targets.yaml``: a cosmic-ray session over its modules, its operators narrowed by
cosmic-ray's operators filter, every mutant run against the target's tests. The run happens in a copy
of the tree under ``.mutation/`` (cosmic-ray rewrites the files it mutates; the working tree is never
touched, and an interrupted run leaves nothing mutated behind). Sessions are resumable (``--resume``).

Survivors are printed with their line; those listed in ``equivalent.yaml`` (an equivalent mutant and
the reason: module, operator, the line's text and, where a line offers one operator several places, the
mutated line) are marked so. The last line is ``mutation score: K/N killed``: K killed of the N mutants
run (equivalent survivors count in N, not in K).

Usage: python scripts/mutation/run.py [--target NAME ...] [--jobs N] [--resume | --retry-survivors] [--report]
       [--list]
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import queue
import shlex
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
WORK = ROOT / ".mutation"
BIN = Path(sys.executable).parent


def _tracked_files() -> list[str]:
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                            capture_output=True).stdout.decode().split("\0")
    return [name for name in listed if name and (ROOT / name).is_file()]


def prepare_tree(target_name: str) -> tuple[Path, Path]:
    """A fresh copy of the tree for target ``target_name`` and an import root whose ``drivemrp`` is that copy. One copy
    per target: cosmic-ray writes each mutant into its session's files, so no other target's tests may read
    them (two targets side by side in one copy would see each other's mutants).

    The import root mirrors the package-dir mapping of pyproject.toml with symlinks, so ``PYTHONPATH``
    set to it imports the copy (the editable install's finder comes after ``sys.path``), in the server
    and in any subprocess a test starts."""
    tree = WORK / "trees" / target_name
    shutil.rmtree(tree, ignore_errors=True)
    for name in _tracked_files():
        target = tree / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    import_root = WORK / "import-roots" / target_name
    shutil.rmtree(import_root, ignore_errors=True)
    package = import_root / "drivemrp"
    package.mkdir(parents=True)
    for entry in (tree / mapping["drivemrp"]).iterdir():
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for name, folder in mapping.items():
        if name != "drivemrp":
            (package / name.split(".", 1)[1]).symlink_to(tree / folder, target_is_directory=True)
    return tree, import_root


def server_environment() -> dict[str, str]:
    env = dict(os.environ)
    env.update({
        "JAX_PLATFORMS": "cpu",
        # Compiled XLA programs shared by every mutant's run: only the mutated function recompiles.
        "JAX_COMPILATION_CACHE_DIR": str(WORK / "jax-cache"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
        "DRIVEMRP_SHARED_REAL_DATA": str(ROOT.parent / "shared" / "data" / "real"),
        "DRIVEMRP_HYPOTHESIS_PROFILE": "mutation",   # tests/conftest.py: no example database, derandomized
        "PYTHONDONTWRITEBYTECODE": "1",
    })
    return env


class ForkServer:
    def __init__(self, slot: int):
        self.socket = WORK / f"server-{slot}" / "socket"
        self.socket.parent.mkdir(parents=True, exist_ok=True)
        self.process = subprocess.Popen([sys.executable, str(HERE / "fork_server.py"), str(self.socket)],
                                        env=server_environment(), stdout=subprocess.PIPE, text=True)
        if self.process.stdout.readline().strip() != "ready":
            raise SystemExit(f"mutation: the fork server of slot {slot} did not start")

    def test_command(self, tree: Path, import_root: Path, tests: list[str]) -> str:
        return shlex.join([sys.executable, str(tree / "scripts" / "mutation" / "run_tests.py"), str(self.socket),
                           str(tree), str(import_root),
                           "-x", "-q", *tests])

    def stop(self):
        self.process.kill()
        self.process.wait()
        self.socket.unlink(missing_ok=True)   # a killed server leaves its socket file behind


def _cosmic(*args: str) -> None:
    subprocess.run([str(BIN / args[0]), *args[1:]], check=True, cwd=WORK, stdout=subprocess.DEVNULL)


def _counts(session: Path) -> tuple[int, int]:
    with sqlite3.connect(session) as db:
        total = db.execute("SELECT COUNT(*) FROM work_items").fetchone()[0]
        done = db.execute("SELECT COUNT(*) FROM work_results").fetchone()[0]
    return done, total


def run_target(target: dict, server: ForkServer, exclude: list[str], resume: bool,
               progress: dict, retry_survivors: bool = False) -> None:
    name = target["name"]
    tree, import_root = prepare_tree(name)
    session = WORK / "sessions" / f"{name}.sqlite"
    config = WORK / "sessions" / f"{name}.toml"
    session.parent.mkdir(parents=True, exist_ok=True)
    command = server.test_command(tree, import_root, target["tests"])
    started = time.monotonic()
    baseline = subprocess.run(shlex.split(command), capture_output=True, text=True)
    baseline_s = time.monotonic() - started
    if baseline.returncode != 0:
        raise SystemExit(f"mutation: target {name}: the tests fail without any mutant "
                         f"(exit {baseline.returncode}):\n{baseline.stdout[-3000:]}")
    config.write_text("\n".join([
        "[cosmic-ray]",
        f"module-path = {json.dumps([str(tree / m) for m in target['modules']])}",
        f"timeout = {max(30.0, 4.0 * baseline_s):.1f}",
        "excluded-modules = []",
        f"test-command = {json.dumps(command)}",
        "[cosmic-ray.distributor]",
        'name = "local"',
        "[cosmic-ray.filters.operators-filter]",
        f"exclude-operators = {json.dumps(exclude)}",
        ""]))
    if resume and session.exists():
        _move_session_to(session, tree)
    if not (resume and session.exists()):
        session.unlink(missing_ok=True)
        _cosmic("cosmic-ray", "init", str(config), str(session))
        _cosmic("cr-filter-operators", str(session), str(config))
    if retry_survivors and session.exists():
        # After new tests: the unexplained survivors (and any run that could not test) go back to pending; the
        # equivalent ones are not run again.
        equivalents = load_equivalents()
        again = [m["job_id"] for m in read_session(session) if m["outcome"] in ("survived", "incompetent")
                 and not equivalent_reason(dict(m, module=_relative(m["module"])), equivalents)]
        with sqlite3.connect(session) as db:
            db.executemany("DELETE FROM work_results WHERE job_id = ?", [(job,) for job in again])
    progress[name] = {"session": session, "baseline_s": baseline_s}
    _cosmic("cosmic-ray", "exec", str(config), str(session))


def _move_session_to(session: Path, tree: Path) -> None:
    """Point a stored session's mutants at ``tree`` (sessions made in another copy keep their results)."""
    with sqlite3.connect(session) as db:
        for (path,) in db.execute("SELECT DISTINCT module_path FROM mutation_specs").fetchall():
            moved = str(tree / _relative(path))
            if moved != path:
                db.execute("UPDATE mutation_specs SET module_path = ? WHERE module_path = ?", (moved, path))


def read_session(session: Path) -> list[dict]:
    """Every mutant of a session: module, line, operator, occurrence, outcome (killed / survived / skipped /
    incompetent / pending)."""
    dumped = subprocess.run([str(BIN / "cosmic-ray"), "dump", str(session)], check=True, capture_output=True,
                            text=True).stdout
    mutants = []
    for line in dumped.splitlines():
        item, result = json.loads(line)
        for mutation in item["mutations"]:
            outcome = "pending"
            if result is not None:
                if result["worker_outcome"] == "skipped":
                    outcome = "skipped"
                elif result["worker_outcome"] != "normal":
                    outcome = "incompetent"
                else:
                    outcome = result["test_outcome"]
            mutants.append({"job_id": item["job_id"], "module": mutation["module_path"],
                            "line": mutation["start_pos"][0], "column": mutation["start_pos"][1],
                            "operator": mutation["operator_name"], "occurrence": mutation["occurrence"], "outcome": outcome,
                            "output": (result or {}).get("output") or ""})
    return mutants


def _relative(module: str) -> str:
    parts = Path(module).parts
    # .mutation/trees/<target>/... (and the per-worker .mutation/tree-<k>/... of older sessions)
    index = next(i for i, part in enumerate(parts) if part == "trees" or part.startswith("tree-"))
    skip = 2 if parts[index] == "trees" else 1
    return str(Path(*parts[index + skip:]))


def load_equivalents() -> list[dict]:
    path = HERE / "equivalent.yaml"
    entries = yaml.safe_load(path.read_text()) if path.exists() else None
    return list(entries or [])


def mutated_line(module_relative: str, line: int, operator_name: str, occurrence: int) -> str:
    """The line as the mutant has it (cosmic-ray's own mutation of the current source)."""
    from cosmic_ray.mutating import mutate_code
    from cosmic_ray.plugins import get_operator

    mutated = mutate_code((ROOT / module_relative).read_text(), get_operator(operator_name)(), occurrence)
    lines = (mutated or "").splitlines()
    return lines[line - 1].strip() if 0 < line <= len(lines) else "?"


def source_line(module_relative: str, line: int) -> str:
    lines = (ROOT / module_relative).read_text().splitlines()
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def annotation_spans(module_relative: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """(start, end) positions of every annotation in a module with postponed annotations (none without)."""
    source = (ROOT / module_relative).read_text()
    tree = ast.parse(source)
    postponed = any(isinstance(node, ast.ImportFrom) and node.module == "__future__"
                    and any(alias.name == "annotations" for alias in node.names) for node in tree.body)
    if not postponed:
        return []
    nodes = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            nodes.append(node.returns)
            arguments = node.args
            nodes += [a.annotation for a in arguments.posonlyargs + arguments.args + arguments.kwonlyargs]
            nodes += [a.annotation for a in (arguments.vararg, arguments.kwarg) if a is not None]
        elif isinstance(node, ast.AnnAssign):
            nodes.append(node.annotation)
    return [((n.lineno, n.col_offset), (n.end_lineno, n.end_col_offset)) for n in nodes if n is not None]


def equivalent_reason(mutant: dict, equivalents: list[dict]) -> str | None:
    """Why a surviving mutant is equivalent: inside an annotation of a module with postponed annotations
    (never evaluated), or listed in equivalent.yaml, matched by module, operator and the line's
    text (not its number, which moves as the file changes)."""
    position = (mutant["line"], mutant["column"])
    if any(start <= position < end for start, end in annotation_spans(mutant["module"])):
        return "inside an annotation (from __future__ import annotations: never evaluated)"
    text = source_line(mutant["module"], mutant["line"])
    if (text.startswith("def ") and mutant["operator"].endswith("ReplaceBinaryOperator_Mul_Div")
            and ", *," in text and ", /," in mutated_line(mutant["module"], mutant["line"], mutant["operator"],
                                                         mutant["occurrence"])):
        return "the keyword-only marker * made the positional-only marker /: callers pass these by keyword"
    for entry in equivalents:
        if not (entry["module"] == mutant["module"] and mutant["operator"].endswith(entry["operator"])
                and entry["line"].strip() == text):
            continue
        # A line with several candidates for one operator names the mutant by the line it makes.
        if "mutated" in entry:
            allowed = [entry["mutated"]] if isinstance(entry["mutated"], str) else entry["mutated"]
            made = mutated_line(mutant["module"], mutant["line"], mutant["operator"], mutant["occurrence"])
            if made not in [text.strip() for text in allowed]:
                continue
        return entry["reason"]
    return None


def report(sessions: dict[str, Path]) -> int:
    equivalents = load_equivalents()
    killed = run = unexplained = 0
    rows = []
    for name, session in sessions.items():
        mutants = [dict(m, module=_relative(m["module"])) for m in read_session(session)]
        counted = [m for m in mutants if m["outcome"] not in ("skipped", "pending")]
        target_killed = sum(m["outcome"] == "killed" for m in counted)
        killed += target_killed
        run += len(counted)
        pending = sum(m["outcome"] == "pending" for m in mutants)
        rows.append(f"{name:18s} {target_killed:5d}/{len(counted):<5d} killed"
                    + (f"  ({pending} not run yet)" if pending else ""))
        for mutant in counted:
            if mutant["outcome"] == "killed":
                continue
            reason = equivalent_reason(mutant, equivalents)
            where = f"{mutant['module']}:{mutant['line']}:{mutant['column']}"
            what = f"{mutant['operator'].split('/')[-1]}#{mutant['occurrence']}"
            line = source_line(mutant["module"], mutant["line"])
            if reason:
                rows.append(f"  equivalent  {where} {what}  `{line}`  -- {reason}")
            else:
                unexplained += 1
                mutated = mutated_line(mutant["module"], mutant["line"], mutant["operator"], mutant["occurrence"])
                rows.append(f"  SURVIVED    {where} {what}  [{mutant['outcome']}]\n      - {line}\n      + {mutated}")
    print("\n".join(rows))
    print(f"unexplained survivors: {unexplained}")
    print(f"mutation score: {killed}/{run} killed")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--target", action="append", help="only these targets (repeatable; default: all)")
    parser.add_argument("--jobs", type=int, default=1, help="targets run side by side, each in its own copy")
    parser.add_argument("--resume", action="store_true", help="keep the sessions and run only what is left")
    parser.add_argument("--retry-survivors", action="store_true",
                        help="keep the sessions, run their survivors again (after new tests) and what is left")
    parser.add_argument("--report", action="store_true", help="only print the report of the stored sessions")
    parser.add_argument("--list", action="store_true", help="list the targets and exit")
    args = parser.parse_args(argv)
    spec = yaml.safe_load((HERE / "targets.yaml").read_text())
    targets = [t for t in spec["targets"] if not args.target or t["name"] in args.target]
    unknown = set(args.target or ()) - {t["name"] for t in spec["targets"]}
    if unknown:
        parser.error(f"unknown target(s) {sorted(unknown)}; expected some of {[t['name'] for t in spec['targets']]}")
    if args.list:
        for target in targets:
            print(f"{target['name']:18s} {' '.join(target['modules'])}  <-  {' '.join(target['tests'])}")
        return 0
    sessions = {t["name"]: WORK / "sessions" / f"{t['name']}.sqlite" for t in targets}
    if args.report:
        return report({n: s for n, s in sessions.items() if s.exists()})
    WORK.mkdir(exist_ok=True)
    (WORK / ".gitignore").write_text("*\n")
    jobs = max(1, min(args.jobs, len(targets)))
    progress: dict = {}
    failures: list[BaseException] = []

    pending: queue.Queue = queue.Queue()
    for target in targets:
        pending.put(target)

    def next_targets():
        while True:
            try:
                yield pending.get_nowait()
            except queue.Empty:
                return

    def work(slot: int):
        server = ForkServer(slot)
        try:
            for target in next_targets():   # each worker takes the next target when it is free
                run_target(target, server, spec["exclude-operators"], args.resume or args.retry_survivors,
                           progress, args.retry_survivors)
        except BaseException as error:  # noqa: BLE001 - reported after the other workers finish
            failures.append(error)
        finally:
            server.stop()

    threads = [threading.Thread(target=work, args=(slot,), daemon=True) for slot in range(jobs)]
    for thread in threads:
        thread.start()
    started = time.monotonic()
    while any(t.is_alive() for t in threads):
        time.sleep(5)
        done = total = 0
        for entry in progress.values():
            d, n = _counts(entry["session"])
            done, total = done + d, total + n
        line = (f"[{time.monotonic() - started:6.0f} s] mutants done {done}/{total} "
                f"({len(progress)}/{len(targets)} targets started)")
        if sys.stderr.isatty():
            print(f"\r{line}", end="", file=sys.stderr, flush=True)
        elif int(time.monotonic() - started) % 60 < 5:
            print(line, file=sys.stderr, flush=True)
    print(file=sys.stderr)
    for error in failures:
        print(f"mutation: {error}", file=sys.stderr)
    if failures:
        return 1
    return report(sessions)


if __name__ == "__main__":
    sys.exit(main())
