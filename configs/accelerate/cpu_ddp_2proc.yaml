# Two CPU processes with gradient all-reduce (gloo), for testing data parallelism without a GPU.
# Note: `--cpu --num_processes 2` silently starts ONE process; MULTI_GPU with use_cpu does start two.
#   accelerate launch --config_file configs/accelerate/cpu_ddp_2proc.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
mixed_precision: 'no'
num_machines: 1
num_processes: 2
machine_rank: 0
use_cpu: true
