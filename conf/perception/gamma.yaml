# Perception constants of the paper (Sec. IV-A); the paper's own code used a 5 cm RoI.
defaults:
  - perception_schema
roi_radius: 0.10
roi_max_points: 1024
normal_max_jump: 0.02
contour_normals: true   # silhouette pixels: normal perpendicular to the view ray (antipodal contacts in one view sit there)
camera: gripper
roi_max_range: 0.7      # [m] RoI points deeper than this are dropped (null: the camera's max_range, the paper).
                        # Far views give the least precise grasps; at 0.7 m the fused set's precision at
                        # the call rises from 0.37 to 0.47 and GraspSR by about 4 points (docs/RESULTS.md)
render_size: null       # [width, height]: the RoI from its own render of the camera at this resolution, on the
                        # perception steps only (null: from the observation image, the paper's chain)
