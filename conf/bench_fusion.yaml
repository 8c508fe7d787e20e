# tools/bench_fusion.py: time the fusion module on synthetic grasp streams.
#   python tools/bench_fusion.py num_envs=4096 grasps_per_env=64 device=cuda
defaults:
  - bench_fusion_schema
  - fusion: gamma
  - _self_

device: auto
seed: 0
num_envs: 4096
grasps_per_env: 64
steps: 50
warmup: 5
profile: false    # also time each stage of the cluster pass (synchronised after every launch)
out: null
