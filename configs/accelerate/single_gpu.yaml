# One GPU: accelerate launch --config_file configs/accelerate/single_gpu.yaml -m drivemrp.vlm.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: 'NO'
mixed_precision: bf16
num_machines: 1
num_processes: 1
gpu_ids: '0'
use_cpu: false
