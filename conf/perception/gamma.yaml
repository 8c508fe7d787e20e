# Perception constants of the paper (Sec. IV-A); the paper's own code used a 5 cm RoI.
defaults:
  - perception_schema
roi_radius: 0.10
roi_max_points: 1024
normal_max_jump: 0.02
camera: gripper
