# tools/bench_update.py: the PPO update of train.py at its observation shapes, under variants of the
# training config (each a list of overrides), timed on the same card in one run.
defaults:
  - train
  - _self_

bench_update:
  policy_meta: checkpoints/b1z1/gamma/policy_meta.json  # observation shapes and action count of a run
  warmup: 1             # untimed updates (cuDNN autotune, allocator)
  iterations: 3         # timed updates per variant
  variants:             # name: overrides of this config; every variant starts from the same weights
    fp32: [train.tf32=false]
    tf32: [train.tf32=true]
    bf16: [train.tf32=true, train.runner.algorithm.use_mixed_precision=true]
  only: null            # names of the variants to time (null = all)
  out: null
