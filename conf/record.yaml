# tools/record.py: the deployment runtime's per-frame inputs of simulated episodes, to an .npz file.
#   python tools/record.py checkpoint=checkpoints/b1z1/gamma/model_961.pt episodes=non_cluttered record.num_episodes=4
#   python tools/record.py checkpoint=... record.num_episodes=2 record.model=policy.onnx record.out=rec.npz
# The task is the checkpoint's run config (as tools/eval.py plays it); the episodes are the first
# record.num_episodes of the stored set `episodes`, one world each, each recorded until it ends.
defaults:
  - train
  - _self_
  - override hydra/job_logging: disabled
checkpoint: ???
episodes: non_cluttered   # the stored episode set, episodes/<robot>/<set>.npz
record:
  num_episodes: 2         # how many of its episodes (one world each)
  max_steps: 200          # stop recording after this many policy steps
  model: null             # an exported ONNX actor driving the simulator (null: the checkpoint's torch actor)
  out: null               # the .npz file (null: recording.npz in the Hydra run folder)
hydra:
  run:
    dir: outputs/record/${now:%Y-%m-%d}/${now:%H-%M-%S}
