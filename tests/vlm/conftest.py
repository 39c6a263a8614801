"""A small dataset folder (made by the real synth job) and the two tiny models, once per session."""

from __future__ import annotations

import pytest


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


def tiny_train_config(model, data, out, *extra):
    from drivemrp.config import load_config
    from drivemrp.vlm.train_config import TrainConfig

    return load_config(TrainConfig, None, [
        f"model={model}", f"data={data}", f"output_dir={out}", "dtype=fp32", "report_to=none",
        "optim.learning_rate=0.01", "optim.warmup_ratio=0.0", "optim.batch_size=2", "optim.max_steps=20",
        "lora.dropout=0.0", "logging_steps=5", "save_steps=10", "eval_steps=10", "max_eval_samples=4", *extra])
