# A tiny random model on CPU: the quickstart and bench learnability. Make the model first:
#   drivemrp vlm tiny --arch qwen2_5_vl --data runs/quickstart/dataset --out runs/tiny-qwen2_5_vl
# Every weight is trained (mode full): a LoRA on random weights has little to adapt, and a frozen random
# vision tower can never learn a visual feature. The trained model lands in OUTPUT_DIR/model.
# Images: capped at 28,672 px each, so a 256 x 448 BEV is read at 112 x 224 and a 448 x 252 front view at 224 x 112:
# 32 tokens per picture, twice the steps per CPU minute of the tiny model's own 144 for the same accuracy
# (docs/lab-notes.md). At that size the 3 px path is 1.5 px, a car 8 x 20 px, dashed and solid lines still apart.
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
image_max_pixels: 28672
# A linear head on the pooled image features asks the pictures for the label directly (dropped after training):
# in SFT only a handful of answer tokens need the pictures, too few to teach a random vision tower the scene facts
# (a contact, the line under a crossing); weight 3 lets the head's gradient dominate and the decoder collapses.
vision_label_loss_weight: 1.0
# A second head on the decoder's last states asks for the label at every answer position, so the decoder carries
# what the pictures show to where it writes the verdicts: with the image-feature head alone the features held the
# contact, yet the decoder wrote its hit verdict from the text before it.
decoder_label_loss_weight: 1.0
dtype: fp32
attention: sdpa
eval_steps: 30
save_steps: 30
logging_steps: 5
report_to: tensorboard
seed: 0
