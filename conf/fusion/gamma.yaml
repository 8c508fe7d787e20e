# Online grasp fusion module, paper Sec. IV-B (constants from the paper unless noted).
defaults:
  - fusion_schema
enabled: true              # false = "GAMMA without fusion": the latest frame's grasps only
grid_size: 64              # 64 x 64 x 64 cells ...
voxel_size: 0.03           # ... of 3 cm, centred on p_goal
max_cells: 256             # cells allocated per world (the 10 cm RoI spans about 155 cells)
grasps_per_cell: 8         # the paper sees about 4 per cell
angle_threshold_deg: 45.0  # tau_angle = pi/4 (the paper's code used pi/2)
cluster_angle_factor: 1.5
cluster_min_count: 3       # tau_count: not given in the paper
min_observations: 1        # > 1 also needs that many merged predictions per valid grasp (1 = the paper; docs/FUSION.md)
symmetric_gripper: true    # a parallel gripper's grasp equals its half turn about the approach axis
num_samples: 128           # K of S_grasp
dgg_beta_position: 0.3     # beta1
dgg_beta_angle: 0.2        # beta2
predict_every: null        # grasp prediction period [policy steps]; null = task.grasp_every (10, the paper's)
cluster_kernel: auto       # block: a block per world, union-find in shared memory (fits 256 x 8); launches: global memory,
                           # for larger tables; auto: block where it fits. Same results, block the fastest
