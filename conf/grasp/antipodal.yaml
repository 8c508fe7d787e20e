# Antipodal pairs in the gripper camera's RoI (the weight-free stand-in for GSNet).
defaults:
  - antipodal_schema
name: antipodal
capacity: 256           # 64 anchors x 4 approach directions
friction: 0.8           # wider than the 0.5 of the ground truth: normals from one depth view are noisy at the silhouettes
num_angles: 4
approach_spread_deg: 45.0
min_width: 0.005
clearance: 0.003
