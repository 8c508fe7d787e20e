# tools/make_episodes.py: write the fixed evaluation episode sets episodes/<robot>/<set>.npz.
defaults:
  - config
  - _self_
  - override hydra/job_logging: disabled
make_episodes:
  sets: [non_cluttered, cluttered]   # each uses conf/scene/<set>.yaml
  set_seeds: {non_cluttered: 100001, cluttered: 100002}   # apart from training seeds (cfg.seed = 0, 1, 2, ...)
  num_scenes: 250                    # worlds an evaluation of all episodes builds
  num_rounds: 4                      # episodes per scene: 250 x 4 = 1000 episodes per set
hydra:
  run:
    dir: .
  output_subdir: null
