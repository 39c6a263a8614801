"""The installed wheel holds every subpackage (a hand-kept list in pyproject.toml once left out sim.av2)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from tests.conftest import REPO_ROOT

PROJECT = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
STAGE_FOLDERS = PROJECT["tool"]["setuptools"]["package-dir"]     # package -> its folder at the top of the tree
DATA_PACKAGES = {"drivemrp.configs": "configs"}                   # folders shipped as package data alone


def test_every_top_level_package_folder_is_mapped():
    """A stage folder (a folder at the top of the tree holding __init__.py) is in the package-dir mapping."""
    folders = {path.parent.name for path in REPO_ROOT.glob("*/__init__.py")} - {"tests"}
    assert folders == set(STAGE_FOLDERS.values()) - set(DATA_PACKAGES.values())


def _packages_on_disk() -> set[str]:
    found = set()
    for package, folder in STAGE_FOLDERS.items():
        for init in (REPO_ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(REPO_ROOT / folder)
            found.add(".".join([package, *relative.parts]))
    return found


def test_pyproject_lists_every_package_folder():
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    listed = set(project["tool"]["setuptools"]["packages"])
    assert listed == _packages_on_disk() | set(DATA_PACKAGES)
    assert project["tool"]["setuptools"]["package-dir"] == STAGE_FOLDERS


def test_built_wheel_imports_every_subpackage(tmp_path):
    # Build from a copy: setuptools reuses an in-tree build/ folder, whose stale files would hide a missing package.
    source = tmp_path / "source"
    shutil.copytree(REPO_ROOT, source, ignore=shutil.ignore_patterns(".git", ".venv", "build", "runs", "*.egg-info",
                                                                     "__pycache__", ".pytest_cache", ".hypothesis", ".mutation",
                                                                     "test-artifacts"))
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--quiet",
                    "-w", str(wheels), str(source)], check=True, capture_output=True, cwd=tmp_path)
    (wheel,) = wheels.glob("drivemrp-*.whl")
    packages = _packages_on_disk()
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        archive.extractall(tmp_path / "site")
    for package in packages:
        assert package.replace(".", "/") + "/__init__.py" in names, package
    for page_file in ("index.html", "review.js", "review.css"):   # package data: the review page
        assert f"drivemrp/review/static/{page_file}" in names, page_file
    # Import from the unpacked wheel only: the repository is not on the path (cwd elsewhere, -I isolates).
    script = ("import importlib, sys; sys.path.insert(0, sys.argv[1]); "
              "[importlib.import_module(p) for p in sys.argv[2:]]; "
              "import drivemrp; assert drivemrp.__file__.startswith(sys.argv[1]), drivemrp.__file__")
    subprocess.run([sys.executable, "-I", "-c", script, str(tmp_path / "site"), *sorted(packages)], check=True,
                   cwd=tmp_path)
    # The default configs ship too, and an installed copy reads them (without them, `train --method grpo` of an
    # installed copy ran on the built-in defaults: LoRA instead of the documented full fine-tune).
    for config in (REPO_ROOT / "configs").rglob("*.yaml"):
        assert "drivemrp/configs/" + config.relative_to(REPO_ROOT / "configs").as_posix() in names, config
    script = ("import sys; sys.path.insert(0, sys.argv[1]); from drivemrp.cli_vlm import DEFAULT_GRPO_CONFIG; "
              "assert str(DEFAULT_GRPO_CONFIG).startswith(sys.argv[1]) and DEFAULT_GRPO_CONFIG.is_file(), "
              "DEFAULT_GRPO_CONFIG")
    subprocess.run([sys.executable, "-I", "-c", script, str(tmp_path / "site")], check=True, cwd=tmp_path)
