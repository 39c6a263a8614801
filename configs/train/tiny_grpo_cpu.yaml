# GRPO of the tiny model against the rules, after SFT (drivemrp train --config configs/train/tiny_cpu.yaml):
#   drivemrp train --method grpo --set model=runs/train-tiny/model
# Each prompt gets num_generations sampled answers; each answer is rewarded from the sample's record (the
# label, the fact precision and recall of its claims, the three-section format) and the group's answers are
# compared with each other (TRL GRPOTrainer). The tiny SFT model is a mode full model, so GRPO trains every
# weight too; its result lands in OUTPUT_DIR/model.
method: grpo
model: runs/train-tiny/model
data: runs/quickstart/dataset
output_dir: runs/grpo-tiny
eval_split: ""
mode: full
inputs:
  bev: true
  front_view: true
  trajectory: drawing
optim:
  # A twentieth of SFT's rate: Adam moves every weight by about the rate each step whatever the gradient's size,
  # and a GRPO gradient from a few sampled answers is mostly noise. In short runs from a tiny SFT model (150 steps
  # of 2 prompts x 4 answers) 1e-3 collapsed the label reward, 2e-4 lowered it, 1e-4 left it flat (lab notes).
  learning_rate: 0.00005
  scheduler: constant
  warmup_ratio: 0.0
  max_steps: 60
  batch_size: 4  # prompts per step; each with num_generations answers
grpo:
  num_generations: 4
  max_completion_length: 288  # the tiny vocabulary writes a caption in 220-270 tokens: a cut answer loses its risk
  temperature: 1.0
  beta: 0.0
  label_weight: 1.0
  fact_precision_weight: 1.0
  fact_recall_weight: 0.5
  format_weight: 0.5
image_max_pixels: 28672  # as the SFT run: the pictures at the size the model learnt them
dtype: fp32
attention: sdpa
save_steps: 30
logging_steps: 2
report_to: tensorboard
seed: 0
