# tools/rollout.py: random actions through the vectorized world, with depth images.
defaults:
  - config
  - _self_

rollout:
  steps: 50
  out: null           # null = the Hydra run folder
  image_worlds: 2
  image_every: 25
  policy: random      # random | approach (scripted drive up to the target)
