# Ground-truth grasps of the target that face the camera (ablations, fast training).
defaults:
  - oracle_schema
name: oracle
capacity: 64
facing_angle_deg: 75.0
position_noise: 0.0
rotation_noise_deg: 0.0
outlier_fraction: 0.0
outlier_radius: 0.10
max_tries: 16
