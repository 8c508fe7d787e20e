# tools/render.py: fused grasps and D_gg over one episode (GAMMA vs a compared run) and a rollout GIF.
#   python tools/render.py checkpoint=PATH render.compare=REACHMM_PATH episodes=non_cluttered render.episode=0
#   python tools/render.py policy=oracle render.out=docs/images
defaults:
  - eval
  - _self_
render:
  episode: 0
  compare: null        # a second checkpoint for the figure (e.g. ReachMM)
  out: null            # null = the Hydra run folder
  max_steps: 1100      # the episode limit (20 s at 50 Hz) plus the lift test
  frame_every: 4       # 12.5 frames per simulated second
  fps: 12
hydra:
  run:
    dir: outputs/render/${now:%Y-%m-%d}/${now:%H-%M-%S}
