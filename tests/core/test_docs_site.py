"""The documentation as a user meets it: the site builds with ``mkdocs build --strict`` (a broken link, a missing
page or a page left out of the navigation fails it), the generated reference pages are current, the README is a
short front page whose links resolve, and nothing in the project points outside the repository (a user's clone
has only the repository)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README_MAX_LINES = 200
# What a clone of the repository does not have: the development workspace beside it and its absolute paths.
OUTSIDE_PATTERNS = [
    (re.compile(r"\.\./shared/(?!data/real\b)"), "a path into ../shared (only tests may read ../shared/data/real)"),
    (re.compile(r"\bDESIGN\.md\b"), "the workspace's DESIGN.md (the design page is docs/design.md)"),
    (re.compile(r"shared/reference"), "the workspace's reference notes (write what users need under docs/)"),
    (re.compile(r"/work/(main|shared|\.library)\b"), "an absolute path of the development machine"),
]
# Only the tests (and CI's runner) may name the real-data folder beside the repository.
SHARED_ALLOWED_UNDER = ("tests/", ".ci/")
MARKDOWN_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def tracked_text_files() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(REPO)) for p in REPO.rglob("*") if p.is_file() and ".git" not in p.parts]
    files = []
    for name in names:
        path = REPO / name
        if path.is_file() and path.suffix not in {".png", ".jpg", ".npz", ".whl"}:
            files.append(path)
    return files


def outside_references(path: Path, text: str) -> list[str]:
    """The lines of ``text`` (the file ``path`` of the repository) that point outside the repository."""
    relative = path.relative_to(REPO).as_posix()
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        for pattern, why in OUTSIDE_PATTERNS:
            if pattern.search(line):
                found.append(f"{relative}:{number}: {why}: {line.strip()[:120]}")
        if "../shared" in line and not relative.startswith(SHARED_ALLOWED_UNDER):
            found.append(f"{relative}:{number}: ../shared outside the tests: {line.strip()[:120]}")
    return found


def test_the_checker_sees_each_kind_of_outside_reference():
    here = REPO / "docs" / "example.md"
    assert outside_references(here, "see `../shared/DESIGN.md`")
    assert outside_references(here, "the format: ../shared/reference/nuplan-format.md")
    assert outside_references(here, "data in ../shared/data/real")     # fine in tests, not in the docs
    assert outside_references(here, "cd /work/main && make")
    assert not outside_references(here, "the [design page](design.md) and docs/nuplan-format.md")
    assert not outside_references(REPO / "tests" / "sim" / "test_x.py", "reads ../shared/data/real/av2")


def test_nothing_in_the_project_points_outside_the_repository():
    found = []
    for path in tracked_text_files():
        if path == Path(__file__).resolve():
            continue   # its own patterns and examples
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        found += outside_references(path, text)
    assert not found, "\n".join(found)


def test_the_readme_is_a_short_front_page_whose_links_resolve():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    for target in MARKDOWN_LINK.findall(text):
        if target.startswith(("http://", "https://", "#", "mailto:")):
            continue
        path = (REPO / target.split("#")[0]).resolve()
        assert path.is_file() and REPO in path.parents, f"README.md links to {target}, which is not in the repository"


def test_the_reference_pages_are_generated_from_the_current_code():
    from drivemrp.docs_reference import main

    assert main(["--check"]) == 0, "run: python -m drivemrp.docs_reference"


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=REPO, capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    for page in ("index.html", "getting-started/index.html", "reference/cli/index.html", "benchmarks/index.html",
                 "lab-notes/index.html", "design/index.html"):
        assert (tmp_path / "site" / page).is_file(), page
