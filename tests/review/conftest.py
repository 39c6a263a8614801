"""A small dataset folder made by the real synth job once per session; each test reviews its own copy."""

from __future__ import annotations

import os
import shutil

import pytest


@pytest.fixture(scope="session")
def review_source_dataset(tmp_path_factory):
    from drivemrp.config import load_config
    from drivemrp.render.scene_sources import ProceduralSource
    from drivemrp.render.synth_config import SynthConfig
    from drivemrp.render.synth_job import run_synth

    out = tmp_path_factory.mktemp("review-dataset")
    config = load_config(SynthConfig, None, [
        "dataset.num_samples=30", "dataset.work_units=2", "dataset.scenes_per_batch=8",
        # 9 scenes: at 0.6 / 0.2 / 0.2 the test split held one scene or none, as the selection happened to go
        "dataset.split_ratios=[0.4, 0.3, 0.3]", "simulator.categories.candidates_per_category=6", "workers=2"])
    run_synth(config, out, ProceduralSource(config.procedural, config.seed), progress=False)
    return out


@pytest.fixture
def dataset(review_source_dataset, tmp_path):
    """A private copy (pictures hard-linked) with no review state yet."""
    def link_pictures(source, target):   # text files copied: a test may change them on disk
        return os.link(source, target) if str(source).endswith(".png") else shutil.copy2(source, target)

    copy = tmp_path / "dataset"
    shutil.copytree(review_source_dataset, copy, copy_function=link_pictures,
                    ignore=shutil.ignore_patterns("review.sqlite*"))
    return copy


def open_session(data_dir, *overrides):
    from drivemrp.config import load_config
    from drivemrp.review.review_config import ReviewConfig
    from drivemrp.review.session import ReviewSession

    return ReviewSession(data_dir, load_config(ReviewConfig, None, list(overrides)))


def client_for(session, **kwargs):
    from fastapi.testclient import TestClient

    from drivemrp.review.web_app import create_app

    return TestClient(create_app(session, **kwargs), base_url="http://127.0.0.1:8765")
