# Main configuration. Every key can be overridden on the command line (Hydra), e.g.
#   python tools/rollout.py robot=b1z1 scene=non_cluttered env.num_envs=16 device=cpu
defaults:
  - config_schema
  - robot: b1z1
  - scene: cluttered
  - sim: mujoco
  - perception: gamma
  - fusion: gamma
  - _self_

device: auto          # auto = CUDA when present, else CPU; or cpu / cuda / cuda:N
seed: 0

env:
  num_envs: null      # null = num_envs_cpu on CPU, num_envs_cuda on CUDA
  num_envs_cpu: 4
  num_envs_cuda: 4096
  episode_length_s: 20.0
  settle_steps: 250   # 1 s of physics after building: clutter comes to rest before the first step
  cameras: true
