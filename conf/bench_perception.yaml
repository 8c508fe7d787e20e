# tools/bench_perception.py: RoI + grasp predictor timing on analytic depth images (no simulator).
#   python tools/bench_perception.py env.num_envs=4096 device=cuda
defaults:
  - config
  - grasp: antipodal
  - _self_

perception:
  roi_max_range: null   # the timing on the camera's whole range, as in the docs' tables (training gates at 0.7 m)

bench:
  steps: 50
  warmup: 5
  out: null
