# tools/eval_fusion.py: fusion quality on predictor streams along scripted approaches.
defaults:
  - config
  - grasp: antipodal
  - _self_

perception:
  roi_max_range: null   # fusion measured on the camera's whole range, as in the docs' tables (training gates at 0.7 m)

scene:
  num_clutter: 0      # isolated targets, as in eval_predictor; override for clutter
eval_fusion:
  steps: 400          # policy steps of the scripted approach (8 s at 50 Hz)
  grasp_every: 10     # the paper's prediction period
  standoff: 0.6       # the approach stops this far (base to target) [m]
  out: null
  facing_angle_deg: 75.0
  paper_tolerance: [0.10, 10.0]
  strict_tolerance: [0.02, 20.0]
