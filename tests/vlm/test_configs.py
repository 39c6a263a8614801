import pytest

from drivemrp.config import load_config
from drivemrp.vlm.train_config import TrainConfig
from tests.conftest import REPO_ROOT

TRAIN_CONFIGS = sorted((REPO_ROOT / "configs" / "train").glob("*.yaml"))
ACCELERATE_CONFIGS = sorted((REPO_ROOT / "configs" / "accelerate").glob("*.yaml"))


@pytest.mark.parametrize("path", TRAIN_CONFIGS, ids=lambda p: p.name)
def test_train_configs_load(path):
    config = load_config(TrainConfig, path)
    assert config.lora.target_modules.startswith(".*language_model")


def test_the_paper_recipe():
    config = load_config(TrainConfig, REPO_ROOT / "configs" / "train" / "qwen2_5_vl_7b_lora.yaml")
    assert config.model == "Qwen/Qwen2.5-VL-7B-Instruct" and config.optim.learning_rate == 1e-4
    assert config.optim.scheduler == "cosine" and config.dtype == "bf16" and config.gradient_checkpointing


@pytest.mark.parametrize("path", ACCELERATE_CONFIGS, ids=lambda p: p.name)
def test_accelerate_configs_are_read_by_accelerate(path):
    from accelerate.commands.config.config_args import load_config_from_file

    config = load_config_from_file(str(path))
    assert config.num_processes >= 1
    assert str(config.distributed_type).split(".")[-1] in {"NO", "MULTI_GPU", "FSDP", "DEEPSPEED"}
    if path.name == "cpu_ddp_2proc.yaml":
        assert config.use_cpu and config.num_processes == 2


def test_full_size_config_has_qwen2_5_vl_7b_parameter_count():
    import torch
    from transformers import Qwen2_5_VLForConditionalGeneration

    from drivemrp.vlm.full_size_bench import qwen2_5_vl_7b_config

    with torch.device("meta"):
        model = Qwen2_5_VLForConditionalGeneration(qwen2_5_vl_7b_config())
    billions = sum(p.numel() for p in model.parameters()) / 1e9
    assert 8.2 < billions < 8.4, billions        # Qwen2.5-VL-7B-Instruct: 8.29 B parameters
