# tools/eval.py: a trained policy (checkpoint=PATH) or the scripted oracle (policy=oracle) on a fixed
# episode set (episodes=non_cluttered|cluttered, from episodes/<robot>/<set>.npz).
#   python tools/eval.py checkpoint=outputs/.../model_1499.pt episodes=cluttered
#   python tools/eval.py policy=oracle episodes=non_cluttered eval.num_episodes=100
# With a checkpoint, the task (robot, reward, fusion, perception, grasp predictor) is the run's own
# (its train_config.yaml); device, seed, eval.* and task.lift come from here.
defaults:
  - train
  - _self_
  - override hydra/job_logging: disabled
checkpoint: null
policy: null              # oracle: the scripted IK policy (gamma_newton/eval/oracle_policy.py)
episodes: non_cluttered
eval:
  num_episodes: null      # the first N episodes (null = all 1000)
  out: null               # null = the Hydra run folder
  method: null            # name in the results row; null = from the run (GAMMA, ReachMM, GAMMA w/o fusion)
  max_steps: null
task:
  lift:
    enabled: true         # LiftSR: close, lift 10 cm, hold, check
hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
