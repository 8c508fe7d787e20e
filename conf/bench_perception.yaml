# tools/bench_perception.py: RoI + grasp predictor timing on analytic depth images (no simulator).
#   python tools/bench_perception.py env.num_envs=4096 device=cuda
defaults:
  - config
  - grasp: antipodal
  - _self_

bench:
  steps: 50
  warmup: 5
  out: null
