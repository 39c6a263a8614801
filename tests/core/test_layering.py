"""The stages import one way (``.importlinter``, checked with import-linter): a planted upward import breaks
the contract, and every module of the core is listed in the core's contract.

The stage folders sit at the top of the tree and are mapped into the ``drivemrp`` namespace by the package
config, which import-linter's graph builder cannot follow; it reads a copy of the sources laid out as the
installed package is (``drivemrp/sim/...``).
"""

import configparser
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
STAGES = ("sim", "render", "vlm", "eval", "review", "experiments")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
# Modules of drivemrp/ that are the command line (above every stage), not the core.
COMMAND_LINE = {"cli", "__main__", "docs_reference"}

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter is not installed (the dev extra)")


def _package_tree(root: Path) -> Path:
    """The sources as the installed package lays them out, under ``root``; returns root."""
    package = root / "drivemrp"
    shutil.copytree(REPO / "drivemrp", package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for stage in STAGES:
        shutil.copytree(REPO / stage, package / stage, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "static"))
    return root


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([str(LINT_IMPORTS), "--config", str(REPO / ".importlinter"), "--no-cache"], cwd=root,
                          env=env, capture_output=True, text=True, timeout=300)


def test_the_stages_keep_their_contracts(tmp_path):
    result = _lint(_package_tree(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


@pytest.mark.parametrize("module, upward", [
    ("vlm/inputs.py", "from drivemrp.eval.report import evaluate"),                 # vlm -> eval
    ("eval/report.py", "from drivemrp.experiments import ablation"),               # eval -> experiments
    ("sim/scoring/api.py", "import drivemrp.render.captions"),                     # sim -> render
    ("review/store.py", "from drivemrp.vlm import predict"),                       # review -> vlm
    ("drivemrp/errors.py", "from drivemrp.sim.scene import model"),                # core -> sim
    ("sim/geometry.py", "import torch"),                                          # the simulator and torch
])
def test_a_planted_upward_import_breaks_a_contract(tmp_path, module, upward):
    root = _package_tree(tmp_path)
    path = root / "drivemrp" / module.removeprefix("drivemrp/")
    path.write_text(path.read_text() + f"\n\n{upward}  # planted\n")
    result = _lint(root)
    assert result.returncode != 0, f"{module}: '{upward}' went unnoticed\n{result.stdout}"
    assert "BROKEN" in result.stdout


def test_every_core_module_is_in_the_core_contract():
    """A new module of drivemrp/ must be put in a layer: listed in the core's contract (it imports no stage),
    or named here as part of the command line."""
    config = configparser.ConfigParser()
    config.read(REPO / ".importlinter")
    listed = {line.strip().removeprefix("drivemrp.")
              for line in config["importlinter:contract:core"]["source_modules"].split() if line.strip()}
    on_disk = {path.stem for path in (REPO / "drivemrp").glob("*.py") if path.stem != "__init__"}
    command_line = {name for name in on_disk if name in COMMAND_LINE or name.startswith("cli")}
    assert listed == on_disk - command_line, (sorted(on_disk - command_line - listed), sorted(listed - on_disk))
