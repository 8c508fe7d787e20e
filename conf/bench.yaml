# tools/bench_env.py: env-steps/s with and without depth cameras.
defaults:
  - config
  - _self_

bench:
  steps: 100
  warmup: 10
  out: null
