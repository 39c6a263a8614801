"""Shared fixtures: small procedural scenes built on the fly (no data on disk needed)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")

REPO_ROOT = Path(__file__).resolve().parent.parent
# The real third-party data beside the repo; a copy of the tree elsewhere (the mutation run) names it.
SHARED_DATA = Path(os.environ.get("DRIVEMRP_SHARED_REAL_DATA", REPO_ROOT.parent / "shared" / "data" / "real"))

if os.environ.get("DRIVEMRP_HYPOTHESIS_PROFILE") == "mutation":
    # Mutation runs (scripts/mutation): the same examples for every mutant, none remembered between runs.
    from hypothesis import settings

    settings.register_profile("mutation", database=None, derandomize=True, deadline=None)
    settings.load_profile("mutation")


@pytest.fixture(scope="session")
def scene_config():
    from drivemrp.sim.sources.procedural.config import ProceduralSceneConfig

    return ProceduralSceneConfig()


@pytest.fixture(scope="session")
def procedural_scenes(scene_config):
    """300 scenes of stream 7 with their metas (generated once per test session)."""
    from drivemrp.sim.sources.procedural.generator import generate_scene

    return [generate_scene(scene_config, 7, index) for index in range(300)]


@pytest.fixture
def one_scene(procedural_scenes):
    return procedural_scenes[0]


def pytest_configure(config):
    config.addinivalue_line("markers", "real_data(path, what): needs real third-party data at path (../shared)")


def pytest_runtest_setup(item):
    """A test marked ``real_data`` skips, naming what is missing, when the data is absent; with ``CI=true`` it
    fails instead: CI always has ../shared, so a skip there would hide a failure."""
    for mark in item.iter_markers(name="real_data"):
        path, what = mark.args
        if not Path(path).exists():
            message = f"{what} is absent: {path} (the real data in ../shared/data/real)"
            if os.environ.get("CI") == "true":
                pytest.fail(f"CI=true and {message}")
            pytest.skip(message)
