# tools/eval_predictor.py: precision and coverage of a grasp predictor on rendered approach views.
defaults:
  - config
  - grasp: antipodal
  - _self_

perception:
  roi_max_range: null   # the predictor measured on the camera's whole range, as in the docs' tables (training gates at 0.7 m)

scene:
  num_clutter: 0      # views of isolated targets; override for clutter
eval:
  views: 200
  out: null
  distance: [0.75, 1.1]
  heading_noise_deg: 10.0
  arm_noise: 0.25
  facing_angle_deg: 75.0
  paper_tolerance: [0.10, 10.0]
  strict_tolerance: [0.02, 20.0]
  dump: false         # true: also write DIR/predictions.npz, every predicted grasp with its nearest ground truth
