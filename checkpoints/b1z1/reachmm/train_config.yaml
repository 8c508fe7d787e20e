device: auto
seed: 0
robot:
  name: b1z1
  usd: assets/usd/b1z1/b1z1.usda
  base_body: trunk
  base_height: 0.465127
  base_max_lin_vel: 1.0
  base_max_lat_vel: 1.0
  base_max_yaw_rate: 1.0
  base_drive_kd: 4000.0
  base_drive_kd_yaw: 1500.0
  arm_joints:
  - joint1
  - joint2
  - joint3
  - joint4
  - joint5
  - joint6
  arm_init:
  - 0.0
  - 1.2
  - -1.0
  - 0.3
  - 0.0
  - 0.0
  arm_stow:
  - 0.0
  - 0.6
  - -1.8
  - 1.2
  - 0.0
  - 0.0
  arm_action_scale: 0.05
  arm_stiffness:
  - 200.0
  - 300.0
  - 300.0
  - 100.0
  - 60.0
  - 30.0
  arm_damping:
  - 10.0
  - 15.0
  - 15.0
  - 5.0
  - 3.0
  - 1.5
  arm_effort_limit:
  - 33.0
  - 33.0
  - 33.0
  - 33.0
  - 33.0
  - 12.0
  arm_armature: 0.01
  gripper_joint: jointGripper
  gripper_mimic_joints: []
  gripper_open: -1.55
  gripper_closed: 0.0
  gripper_stiffness: 40.0
  gripper_damping: 2.0
  gripper_effort_limit: 20.0
  grasp_body: link06
  grasp_offset:
  - 0.17
  - 0.0305
  - 0.0
  gripper_geometry:
    max_opening: 0.079
    finger_depth: 0.079
    finger_width: 0.072
    finger_thickness: 0.027
    palm_depth: 0.077
    palm_width: 0.069
    palm_height: 0.082
    tip_to_grasp: 0.03
  gripper_name: z1
  planner:
    footprint:
    - 0.45
    - 0.7
    - 0.3
    robot_boxes:
    - - 0.42
      - 0.67
      - 0.24
      - 0.03
      - 0.545
    - - 0.41
      - 0.0
      - 0.11
      - 0.545
      - 2.0
    arm_link_radius: null
    arm_gain: null
    approach_swing: null
    transit_height: null
    arm_step: null
  cameras:
    gripper:
      body: link06
      pos:
      - 0.05
      - 0.0
      - 0.09
      forward:
      - 0.966
      - 0.0
      - -0.259
      up:
      - 0.0
      - 0.0
      - 1.0
      width: 64
      height: 64
      hfov_deg: 65.0
      vfov_deg: 40.0
      min_range: 0.05
      max_range: 10.0
      model: Intel RealSense D415
    head:
      body: trunk
      pos:
      - 0.495
      - 0.0
      - 0.03
      forward:
      - 0.94
      - 0.0
      - -0.342
      up:
      - 0.0
      - 0.0
      - 1.0
      width: 64
      height: 64
      hfov_deg: 75.0
      vfov_deg: 65.0
      min_range: 0.5
      max_range: 3.86
      model: Azure Kinect DK (NFOV unbinned)
  expected_mass:
    b1: 62.6
    z1_with_gripper: 5.22
scene:
  name: cluttered
  objects:
  - bottle
  - bread
  - can
  - cereal
  - lemon
  - milk
  - mug
  - duck
  - teddy
  num_clutter: 10
  receptacle_kinds:
  - table
  - counter
  - shelf
  receptacle_height:
  - 0.4
  - 1.0
  receptacle_size_x:
  - 0.6
  - 1.2
  receptacle_size_y:
  - 0.45
  - 0.8
  num_obstacles:
  - 0
  - 3
  obstacle_size:
  - 0.15
  - 0.45
  obstacle_height:
  - 0.2
  - 0.8
  robot_distance:
  - 1.0
  - 3.0
  robot_clearance: 0.55
  object_gap: 0.01
  edge_margin: 0.03
  drop_height: 0.005
  episodes_per_world: 8
sim:
  solver: mujoco
  physics_hz: 250.0
  decimation: 5
  njmax: 320
  nconmax: 64
  iterations: 20
  ls_iterations: 15
  print_iteration_limits: false
  multiccd: true
  contact_gap: 0.01
  cuda_graph: true
  capture_step: false
  compile_observations: false
  nan_guard_max_speed: 100.0
  render:
    order: tiled
    tile:
    - 8
    - 8
    block_dim: 64
  cuda_output: cubin
env:
  num_envs: null
  num_envs_cpu: 4
  num_envs_cuda: 4096
  episode_length_s: 20.0
  settle_steps: 250
  cameras: true
perception:
  roi_radius: 0.1
  roi_max_points: 1024
  normal_max_jump: 0.02
  contour_normals: true
  camera: gripper
  roi_max_range: 0.7
  render_size: null
fusion:
  enabled: true
  grid_size: 64
  voxel_size: 0.03
  max_cells: 256
  grasps_per_cell: 8
  angle_threshold_deg: 45.0
  cluster_angle_factor: 1.5
  cluster_min_count: 3
  min_observations: 1
  symmetric_gripper: true
  num_samples: 128
  dgg_beta_position: 0.3
  dgg_beta_angle: 0.2
  cluster_kernel: auto
  predict_every: null
rollout: null
grasp:
  name: antipodal
  capacity: 256
  friction: 0.5
  num_angles: 4
  approach_spread_deg: 45.0
  min_width: 0.005
  clearance: 0.003
  contact_offsets:
  - 0.0
  - 0.01
  - 0.02
  - 0.025
  crease_angle_deg: 20.0
  face_radius: 0.03
  planar_angle_deg: 2.0
  silhouette_inset: 1.0
eval: null
episodes: null
checkpoint: null
policy: null
make_episodes: null
oracle: null
render: null
trace: null
eval_fusion: null
task:
  grasp_every: 10
  grasp_frame: base
  grasp_relative_features: true
  state:
  - arm_q
  - gripper_q
  - base_velocity_body
  - goal_in_frame
  - gripper_position_in_frame
  - gripper_rotation_6d
  - previous_actions
  - episode_progress
  privileged: []
  reach_score: 0.1
  depth_scale: 4.0
  grasp_action_threshold: 0.0
  terminations:
  - grasp_call
  - time_out
  success_radius: 0.15
  gaze_distance: 0.15
  gaze_angle_deg: 10.0
  grasp_sr_tolerance:
  - 0.1
  - 10.0
  stats_window: 256
  lift:
    enabled: false
    height: 0.1
    close_steps: 25
    lift_steps: 50
    hold_steps: 25
    min_rise: 0.05
  call_diagnosis: false
  curriculum:
    enabled: true
    levels: 5
    start_distance:
    - 0.7
    - 1.1
    start_heading_deg: 30.0
reward:
  name: reach
  grasp_observation: reach
  fused_score: mean
  terms:
    reach:
      weight: 1.0
    success:
      weight: 2.0
      params:
        radius: 0.15
    slack:
      weight: -0.01
    failed_call:
      weight: -0.01
      params:
        radius: 0.15
        discount: 0.99
    force:
      weight: -0.0001
    ground_truth_grasp:
      weight: 10.0
train:
  max_iterations: 280
  resume: checkpoints/b1z1/reachmm/model_683.pt
  resume_widen_inputs: false
  max_wall_s: 890.0
  log_dir: /tmp/gn/dtrain_r
  tf32: true
  cudnn_benchmark: false
  compile_encoders: true
  runner:
    num_steps_per_env: 24
    save_interval: 50
    obs_groups:
      actor:
      - state
      - grasp
      - depth
      critic:
      - state
      - grasp
      - depth
    logger: tensorboard
    algorithm:
      class_name: PPO
      num_learning_epochs: 5
      num_mini_batches: 4
      learning_rate: 0.001
      schedule: adaptive
      desired_kl: 0.01
      gamma: 0.99
      lam: 0.95
      clip_param: 0.2
      entropy_coef: 0.005
      value_loss_coef: 1.0
      max_grad_norm: 1.0
      share_cnn_encoders: false
    actor:
      class_name: gamma_newton.rl.models:GammaModel
      hidden_dims:
      - 256
      - 128
      - 64
      activation: elu
      obs_normalization: true
      pointnet_dims:
      - 64
      - 128
      - 256
      cnn_channels:
      - 16
      - 32
      - 32
      cnn_latent_dim: 128
      cnn_channels_last: false
      cnn_input_channel_multiple: 1
      distribution_cfg:
        class_name: GaussianDistribution
        init_std: 1.0
        std_range:
        - 1.0e-06
        - 1000000.0
    critic:
      class_name: gamma_newton.rl.models:GammaModel
      raw_groups:
      - privileged
      hidden_dims:
      - 256
      - 128
      - 64
      activation: elu
      obs_normalization: true
      pointnet_dims:
      - 64
      - 128
      - 256
      cnn_channels:
      - 16
      - 32
      - 32
      cnn_latent_dim: 128
      cnn_channels_last: false
      cnn_input_channel_multiple: 1
bench: null
bench_train: null
bench_update: null
bench_render: null
record: null
