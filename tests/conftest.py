"""Shared fixtures: small procedural scenes built on the fly (no data on disk needed); a small dataset folder
(made by the real synth job) and the two tiny models, once per session, for the vlm and experiments tests."""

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


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory):
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    out = tmp_path_factory.mktemp("vlm-dataset")
    # Splits go by scene (11 here): 0.6 / 0.1 / 0.3 leaves 20 / 11 / 9 samples; at 0.6 / 0.2 / 0.2 the test
    # split held one sample, too few for the ablation's paired comparison.
    config = load_config(SynthConfig, None, [
        "dataset.num_samples=40", "dataset.work_units=2", "dataset.scenes_per_batch=8",
        "dataset.split_ratios=[0.6, 0.1, 0.3]", "dataset.write_plain_images=true",
        "simulator.categories.candidates_per_category=6", "workers=2"])
    run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory, dataset_dir):
    from drivemrp.vlm.tiny_models import build_tiny_model

    folder = tmp_path_factory.mktemp("tiny-models")
    return {arch: build_tiny_model(arch, folder / arch, data_dir=dataset_dir, seed=0)
            for arch in ("qwen2_5_vl", "llava")}
