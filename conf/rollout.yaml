# tools/rollout.py: random actions through the vectorized world, with depth images.
defaults:
  - config
  - _self_

rollout:
  steps: 50
  out: null           # null = the Hydra run folder
  image_worlds: 2
  image_every: 25
  image_max_depth: 4.0   # colour ramp of the PNGs: 0 m (yellow) .. this (blue)
  policy: random      # random | approach (scripted drive up to the target)
