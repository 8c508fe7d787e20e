# tools/trace_fused_scores.py: fused-score scale and D_gg along the scripted oracle's approaches.
#   python tools/trace_fused_scores.py device=cpu eval.num_episodes=4
#   python tools/trace_fused_scores.py device=cpu eval.num_episodes=4 reward.fused_score=sum
defaults:
  - eval
  - _self_

perception:
  roi_max_range: null   # the traces on the camera's whole range, as in the docs' tables (training gates at 0.7 m)
episodes: non_cluttered
eval:
  num_episodes: 4         # one world per episode
trace:
  steps: 400              # 8 s at 50 Hz
  every: 20
  out: outputs/trace_fused_scores/${reward.fused_score}.json
hydra:
  run:
    dir: outputs/trace_fused_scores/${now:%Y-%m-%d}/${now:%H-%M-%S}
