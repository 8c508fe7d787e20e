# tools/bench_train.py: one training iteration of train.py's path, and each phase of it.
defaults:
  - train
  - _self_

bench_train:
  warmup: 1             # untimed iterations (kernel compiles, CUDA-graph capture)
  iterations: 3         # timed iterations: collection and PPO update as rsl-rl times them
  phase_iterations: 1   # iterations with the env's phase timer on (each phase synchronised)
  out: null
  compare_capture: false   # CUDA: then turn sim.capture_step on in the same env and time the same iterations again
