# Data parallel over every GPU of one machine (the paper: 8). Set num_processes to the GPU count.
#   accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
mixed_precision: bf16
num_machines: 1
num_processes: 8
gpu_ids: all
machine_rank: 0
main_training_function: main
use_cpu: false
