# The paper's recipe: Qwen2.5-VL-7B-Instruct, LoRA on the language model, lr 1e-4, AdamW, cosine,
# bf16, FlashAttention where installed (else SDPA, logged), gradient checkpointing; 8 GPUs:
#   accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train \
#       --config configs/train/qwen2_5_vl_7b_lora.yaml
model: Qwen/Qwen2.5-VL-7B-Instruct
data: runs/dataset
output_dir: runs/train-qwen2_5_vl_7b_lora
eval_split: val
max_eval_samples: 500
inputs:
  bev: true
  front_view: true
  trajectory: drawing
lora:
  r: 64
  alpha: 128
  dropout: 0.05
optim:
  learning_rate: 0.0001
  scheduler: cosine
  warmup_ratio: 0.03
  weight_decay: 0.0
  epochs: 3
  batch_size: 2
  gradient_accumulation: 4
dtype: bf16
attention: flash_attention_2
gradient_checkpointing: true
image_max_pixels: 401408  # 512 x 784 px: up to 512 visual tokens per image after the 2x2 merge
eval_steps: 500
save_steps: 500
logging_steps: 10
report_to: tensorboard
seed: 0
