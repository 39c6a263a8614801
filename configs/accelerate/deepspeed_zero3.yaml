# DeepSpeed ZeRO-3 (parameters sharded too: the largest models). Needs `pip install deepspeed`.
#   accelerate launch --config_file configs/accelerate/deepspeed_zero3.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: DEEPSPEED
mixed_precision: bf16
num_machines: 1
num_processes: 8
machine_rank: 0
deepspeed_config:
  zero_stage: 3
  offload_optimizer_device: none
  offload_param_device: none
  gradient_accumulation_steps: auto
  gradient_clipping: auto
  zero3_init_flag: true
  zero3_save_16bit_model: true
use_cpu: false
