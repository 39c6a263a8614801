"""The training config (``configs/train/*.yaml``): model, data, inputs, LoRA, optimisation, precision."""

from __future__ import annotations

import dataclasses
from typing import Literal

from drivemrp.config import section, setting
from drivemrp.vlm.inputs import InputConfig
from drivemrp.vlm.training_modes import TrainingMode

# LoRA on the language model's linear layers only: the vision tower also has gate/up/down projections.
LANGUAGE_MODEL_LINEARS = r".*language_model.*\.(q_proj|k_proj|v_proj|o_proj|gate_proj|up_proj|down_proj)"


@dataclasses.dataclass(frozen=True)
class LoraSettings:
    r: int = setting(16, min=1, max=1024, doc="LoRA rank")
    alpha: int = setting(32, min=1, max=4096)
    dropout: float = setting(0.05, min=0.0, max=0.9)
    target_modules: str = setting(LANGUAGE_MODEL_LINEARS, doc="regex of the modules that get adapters")


@dataclasses.dataclass(frozen=True)
class OptimSettings:
    learning_rate: float = setting(1e-4, min=1e-8, max=1.0)
    scheduler: Literal["cosine", "linear", "constant", "constant_with_warmup"] = setting("cosine", doc="learning-rate schedule")
    warmup_ratio: float = setting(0.03, min=0.0, max=0.5)
    weight_decay: float = setting(0.0, min=0.0, max=1.0)
    epochs: float = setting(1.0, min=0.01, max=1000.0)
    max_steps: int = setting(-1, min=-1, max=10_000_000, doc="-1: train for `epochs`")
    batch_size: int = setting(1, min=1, max=4096, doc="per device")
    gradient_accumulation: int = setting(1, min=1, max=4096)
    max_grad_norm: float = setting(1.0, min=0.0, max=1000.0)


@dataclasses.dataclass(frozen=True)
class GrpoSettings:
    """``method: grpo``: TRL's GRPOTrainer, rewarded by the rules' record of each sample (vlm/grpo_rewards.py)."""

    num_generations: int = setting(4, min=2, max=256, doc="answers sampled per prompt (the group compared)")
    max_completion_length: int = setting(256, min=8, max=8192, doc="tokens per sampled answer")
    temperature: float = setting(1.0, min=0.05, max=5.0, doc="sampling temperature of the answers")
    beta: float = setting(0.0, min=0.0, max=10.0, doc="KL penalty to the starting model (0: none, no reference "
                                                      "model kept)")
    label_weight: float = setting(1.0, min=0.0, max=100.0, doc="reward: the risk named equals the rules' label")
    fact_precision_weight: float = setting(1.0, min=0.0, max=100.0,
                                           doc="reward: the answer's claims that the record bears out, of all it makes")
    fact_recall_weight: float = setting(0.5, min=0.0, max=100.0,
                                        doc="reward: the reference's facts the answer states correctly")
    format_weight: float = setting(0.5, min=0.0, max=100.0,
                                   doc="reward: the three sections in order (half) and no sentence written twice "
                                       "(half)")
    sft_adapter: str = setting("", doc="a LoRA adapter of an SFT run on `model`, merged into it before GRPO "
                                       "('' = `model` is the SFT model itself, e.g. a mode full run's model folder)")

    def weights(self) -> dict[str, float]:
        return {"label": self.label_weight, "fact_precision": self.fact_precision_weight,
                "fact_recall": self.fact_recall_weight, "format": self.format_weight}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """``drivemrp train`` / ``accelerate launch -m drivemrp.vlm.train``."""

    method: Literal["sft", "grpo"] = setting("sft", doc="sft: supervised on the captions (TRL SFTTrainer); grpo: "
                                                       "reinforcement from the rules' record of each sample (TRL "
                                                       "GRPOTrainer, section grpo), starting from an SFT model")
    model: str = setting("Qwen/Qwen2.5-VL-7B-Instruct", doc="local folder or hub id of the base model")
    data: str = setting("runs/dataset", doc="the dataset folder (drivemrp synth)")
    output_dir: str = setting("runs/train", doc="checkpoints, the adapter, TensorBoard logs")
    train_split: str = setting("train", doc="the split to train on")
    eval_split: str = setting("val", doc="'' = no evaluation")
    max_train_samples: int = setting(0, min=0, max=100_000_000, doc="0 = all")
    max_eval_samples: int = setting(0, min=0, max=100_000_000, doc="0 = all")
    mode: TrainingMode = setting("lora", doc="lora: adapters on the language model (vision frozen); lora_vision: "
                                             "the adapters plus the vision tower and projector trained fully; "
                                             "full: every weight (tiny random models)")
    inputs: InputConfig = section(InputConfig)
    lora: LoraSettings = section(LoraSettings)
    optim: OptimSettings = section(OptimSettings)
    grpo: GrpoSettings = section(GrpoSettings)
    dtype: Literal["bf16", "fp16", "fp32"] = setting("bf16", doc="falls back (and says so) where unsupported")
    attention: Literal["sdpa", "flash_attention_2", "eager"] = setting("sdpa", doc="flash_attention_2 falls "
                                                                               "back to sdpa where not installed")
    gradient_checkpointing: bool = setting(False)
    image_min_pixels: int = setting(0, min=0, max=100_000_000, doc="floor per image for pixel-budget processors "
                                                                    "(Qwen-VL: 28 x 28 px per token; 0 = its own)")
    image_max_pixels: int = setting(0, min=0, max=100_000_000, doc="cap per image for the processor (0 = its own); "
                                                                    "saved with the adapter, so predict uses it too")
    risk_loss_weight: float = setting(
        1.0, min=1.0, max=1000.0,
        doc="the answer's tokens after its '#Trajectory risk:' header count this many times in the loss (weighted "
            "mean; 1 = the plain token mean): the risk is a handful of a caption's ~150 tokens. TRL 1.16 then runs "
            "one more forward pass per step for its token metrics")
    risk_only_answer_share: float = setting(
        0.0, min=0.0, max=1.0,
        doc="share of the training samples whose answer is cut to its '#Trajectory risk:' section (same prompt): "
            "their label must be read from the pictures, not from the analysis before it; chosen by a hash of the "
            "sample id and the seed; the eval split keeps whole answers")
    sentence_dropout: float = setting(
        0.0, min=0.0, max=0.9,
        doc="each sentence of a training answer's scene description and trajectory analysis is left out with "
            "this probability (headers and the risk section kept; chosen by a hash of the sample id and the "
            "seed): the model learns that a sentence is optional, so GRPO's sampled answers try leaving out "
            "what the model cannot read off the pictures (vlm/sentence_dropout.py); the eval split keeps whole "
            "answers")
    vision_label_loss_weight: float = setting(
        0.0, min=0.0, max=100.0,
        doc="weight of an auxiliary loss: a linear head on the pooled image features the decoder receives "
            "predicts the sample's label (read from its answer), teaching the vision tower the risk's causes "
            "directly; the head is dropped after training (0 = off; 1 in tiny_cpu.yaml; "
            "vlm/vision_label_loss.py)")
    decoder_label_loss_weight: float = setting(
        0.0, min=0.0, max=100.0,
        doc="weight of an auxiliary loss: a linear head on the decoder's last hidden state predicts the sample's "
            "label at every position that predicts an answer token, so the decoder's attention learns to carry "
            "what the pictures show to where it writes the verdicts; the head is dropped after training (0 = "
            "off; vlm/decoder_label_loss.py)")
    eval_steps: int = setting(200, min=1, max=10_000_000)
    save_steps: int = setting(200, min=1, max=10_000_000)
    save_total_limit: int = setting(3, min=1, max=1000)
    logging_steps: int = setting(10, min=1, max=10_000_000)
    report_to: Literal["tensorboard", "none"] = setting("tensorboard", doc="TensorBoard logs in output_dir/runs")
    resume: bool = setting(True, doc="continue from the last checkpoint in output_dir if there is one")
    seed: int = setting(0, min=0, max=2**31 - 1)
    dataloader_workers: int = setting(0, min=0, max=64)

    def __post_init__(self):
        if self.method == "grpo":
            sft_only = {"risk_loss_weight": self.risk_loss_weight != 1.0,
                        "risk_only_answer_share": self.risk_only_answer_share > 0,
                        "sentence_dropout": self.sentence_dropout > 0,
                        "vision_label_loss_weight": self.vision_label_loss_weight > 0,
                        "decoder_label_loss_weight": self.decoder_label_loss_weight > 0}
            if any(sft_only.values()):
                names = ", ".join(name for name, on in sft_only.items() if on)
                raise ValueError(f"method grpo with {names}: these shape the SFT loss, which GRPO does not use; "
                                 "set them to their defaults (--set vision_label_loss_weight=0 ...)")
            if not any(self.grpo.weights().values()):
                raise ValueError("method grpo with every reward weight 0: nothing to learn from")
        # The image-feature head teaches the vision tower, which mode lora freezes: under lora it would train
        # a head on features that never change, so the combination is refused when the config is read.
        if self.vision_label_loss_weight > 0 and self.mode == "lora":
            raise ValueError("vision_label_loss_weight > 0 with mode lora: the vision tower is frozen under lora, "
                             "so the label loss could not teach it; use mode lora_vision or full, or also "
                             "--set vision_label_loss_weight=0")
