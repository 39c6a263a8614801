# Fully sharded data parallel (parameters, gradients and optimizer state sharded over the GPUs).
#   accelerate launch --config_file configs/accelerate/fsdp.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: FSDP
mixed_precision: bf16
num_machines: 1
num_processes: 8
machine_rank: 0
fsdp_config:
  fsdp_version: 2
  fsdp_auto_wrap_policy: TRANSFORMER_BASED_WRAP
  fsdp_transformer_layer_cls_to_wrap: Qwen2_5_VLDecoderLayer,Qwen2_5_VLVisionBlock
  fsdp_state_dict_type: SHARDED_STATE_DICT
  fsdp_cpu_ram_efficient_loading: true
  fsdp_offload_params: false
  fsdp_reshard_after_forward: true
  fsdp_activation_checkpointing: false  # use the training config's gradient_checkpointing instead
use_cpu: false
