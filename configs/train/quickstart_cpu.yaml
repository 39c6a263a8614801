# The quickstart's training (scripts/quickstart.sh): the tiny random Qwen2.5-VL on CPU, every weight trained, for
# a fixed number of steps, so that a first run on a 2-core machine shows a model that has learned the risk from
# the pictures within minutes. Everything else is tiny_cpu.yaml's setting (its comments say why):
#   drivemrp vlm tiny --arch qwen2_5_vl --dims tiny_wide --data runs/quickstart/dataset --out runs/quickstart/tiny-qwen2_5_vl
#   drivemrp train --config configs/train/quickstart_cpu.yaml
model: runs/quickstart/tiny-qwen2_5_vl
data: runs/quickstart/dataset
output_dir: runs/quickstart/train
eval_split: ""          # no eval passes: every CPU second goes to training steps
mode: full
inputs:
  bev: true
  front_view: true
  trajectory: drawing
optim:
  learning_rate: 0.001  # tiny_cpu.yaml's: larger steps learn sooner but some answers start repeating a sentence
  scheduler: cosine     # falls to zero at the last step: the model stops on settled weights
  warmup_ratio: 0.0
  max_steps: 1100       # 4,400 samples, about 2.7 passes over the 1,635 training samples
  batch_size: 4
image_max_pixels: 28672
vision_label_loss_weight: 1.0
decoder_label_loss_weight: 1.0
dtype: fp32
attention: sdpa
save_steps: 100         # a killed run resumes from the last of these
logging_steps: 25
report_to: tensorboard
seed: 0
