# GRPO of Qwen2.5-VL-7B-Instruct against the rules, after the SFT recipe (configs/train/qwen2_5_vl_7b_lora.yaml):
# the SFT adapter is merged into the base, a new LoRA is trained with GRPO, and the result is merged and saved
# as a whole model in OUTPUT_DIR/model. 8 GPUs:
#   accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train \
#       --config configs/train/qwen2_5_vl_7b_grpo.yaml
# Not yet run on a GPU: the batch and lengths below are the SFT recipe's scale, not measured settings.
method: grpo
model: Qwen/Qwen2.5-VL-7B-Instruct
data: runs/dataset
output_dir: runs/grpo-qwen2_5_vl_7b
eval_split: ""
mode: lora
inputs:
  bev: true
  front_view: true
  trajectory: drawing
lora:
  r: 64
  alpha: 128
  dropout: 0.05
optim:
  learning_rate: 0.000005  # GRPO moves a trained model: a twentieth of SFT's rate
  scheduler: constant
  warmup_ratio: 0.0
  max_steps: 500
  batch_size: 2  # prompts per device and step; each with num_generations answers
  gradient_accumulation: 4
grpo:
  num_generations: 8
  max_completion_length: 384
  temperature: 1.0
  beta: 0.0
  label_weight: 1.0
  fact_precision_weight: 1.0
  fact_recall_weight: 0.5
  format_weight: 0.5
  sft_adapter: runs/train-qwen2_5_vl_7b_lora/adapter
dtype: bf16
attention: flash_attention_2
gradient_checkpointing: true
image_max_pixels: 401408  # as the SFT recipe
save_steps: 100
logging_steps: 5
report_to: tensorboard
seed: 0
