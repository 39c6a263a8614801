# A tiny random model on CPU: the quickstart and bench learnability. Make the model first:
#   drivemrp vlm tiny --arch qwen2_5_vl --data runs/quickstart/dataset --out runs/tiny-qwen2_5_vl
# Every weight is trained (mode full): a LoRA on random weights has little to adapt, and a frozen random
# vision tower can never learn a visual feature. The trained model lands in OUTPUT_DIR/model.
# Images: the tiny model's own budget, 256 x 448 px = 144 tokens per BEV or front view.
model: runs/tiny-qwen2_5_vl
data: runs/quickstart/dataset
output_dir: runs/train-tiny
eval_split: val
max_eval_samples: 32
mode: full
inputs:
  bev: true
  front_view: true
  trajectory: drawing
lora:
  r: 16
  alpha: 32
  dropout: 0.0
optim:
  learning_rate: 0.001  # AdamW on a 285k-parameter model from scratch
  scheduler: cosine
  warmup_ratio: 0.0
  max_steps: 120
  batch_size: 4
dtype: fp32
attention: sdpa
eval_steps: 30
save_steps: 30
logging_steps: 5
report_to: tensorboard
seed: 0
