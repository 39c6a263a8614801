# LLaMA-Factory 0.9.5: a LoRA on a Qwen2.5-VL model, trained on a DriveMRP dataset's llamafactory/ folder.
# Run from the repository root, in LLaMA-Factory's own environment (docs/training.md, "LLaMA-Factory"):
#   .venv-llamafactory/bin/llamafactory-cli train scripts/recipes/llamafactory_qwen2_5_vl_lora.yaml
# As written it trains the quickstart's tiny model for a few CPU steps; on a GPU set model_name_or_path to a
# checkpoint (Qwen/Qwen2.5-VL-7B-Instruct), bf16: true, and remove use_cpu and max_steps.

### model
model_name_or_path: runs/quickstart/tiny-qwen2_5_vl
image_max_pixels: 114688          # 256 x 448: the BEV at its own size (144 visual tokens)
trust_remote_code: false

### method
stage: sft
do_train: true
finetuning_type: lora
lora_rank: 16
lora_target: all

### dataset (synth wrote dataset_info.json and drivemrp_{train,val,test}.json there; image paths are relative to it)
dataset_dir: runs/quickstart/dataset/llamafactory
media_dir: runs/quickstart/dataset/llamafactory
dataset: drivemrp_train
template: qwen2_vl
cutoff_len: 2048
overwrite_cache: true
preprocessing_num_workers: 2

### output
output_dir: runs/llamafactory-lora
logging_steps: 1
save_steps: 500
overwrite_output_dir: true
report_to: none

### train
per_device_train_batch_size: 1
gradient_accumulation_steps: 1
learning_rate: 1.0e-4
max_steps: 3
lr_scheduler_type: cosine
warmup_ratio: 0.0
bf16: false
use_cpu: true
