# DeepSpeed ZeRO-2 (optimizer state and gradients sharded). Needs `pip install deepspeed` on the GPU machine.
#   accelerate launch --config_file configs/accelerate/deepspeed_zero2.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: DEEPSPEED
mixed_precision: bf16
num_machines: 1
num_processes: 8
machine_rank: 0
deepspeed_config:
  zero_stage: 2
  offload_optimizer_device: none
  offload_param_device: none
  gradient_accumulation_steps: auto
  gradient_clipping: auto
  zero3_init_flag: false
use_cpu: false
