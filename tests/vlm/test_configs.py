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
