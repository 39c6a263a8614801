# A tiny random model on CPU: the quickstart and the tests. Make the model first:
#   drivemrp vlm tiny --arch qwen2_5_vl --data runs/quickstart/dataset --out runs/tiny-qwen2_5_vl
model: runs/tiny-qwen2_5_vl
data: runs/quickstart/dataset
output_dir: runs/train-tiny
eval_split: val
max_eval_samples: 32
inputs:
  bev: true
  front_view: true
  trajectory: drawing
lora:
  r: 16
  alpha: 32
  dropout: 0.0
optim:
  learning_rate: 0.01  # high: a random model must move within minutes
  scheduler: cosine
  warmup_ratio: 0.0
  max_steps: 60
  batch_size: 2
dtype: fp32
attention: sdpa
eval_steps: 30
save_steps: 30
logging_steps: 5
report_to: tensorboard
seed: 0
