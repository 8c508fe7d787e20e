# Unitree B1 quadruped (legs held in the standing pose, base driven in SE(2)) + Unitree Z1 arm and
# gripper. The asset and the numbers' sources: assets/usd/b1z1/README.md and docs/ASSETS.md.
defaults:
  - robot_schema
name: b1z1
usd: assets/usd/b1z1/b1z1.usda
base_body: trunk
base_height: 0.465127       # trunk origin above the floor with the feet on it (asset customData)
base_max_lin_vel: 1.0       # [m/s]
base_max_lat_vel: 1.0       # [m/s] legged: lateral steps at the forward speed
base_max_yaw_rate: 1.0      # [rad/s]
base_drive_kd: 4000.0       # velocity drive of the D6 x/y joint [N s/m]
base_drive_kd_yaw: 1500.0   # [N m s/rad]
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6]
arm_init: [0.0, 1.2, -1.0, 0.3, 0.0, 0.0]   # arm raised, gripper pitched 29 deg down (pitch = q2 + q3 + q4)
arm_stow: [0.0, 0.6, -1.8, 1.2, 0.0, 0.0]   # gripper 0.37 m ahead of the base origin, 1.08 m high (behind the hips' 0.45 m)
arm_action_scale: 0.05      # [rad per policy step at |a| = 1]
arm_stiffness: [200.0, 300.0, 300.0, 100.0, 60.0, 30.0]
arm_damping: [10.0, 15.0, 15.0, 5.0, 3.0, 1.5]
arm_effort_limit: [33.0, 33.0, 33.0, 33.0, 33.0, 12.0]   # Unitree Z1 joint torques [N m]
arm_armature: 0.01
gripper_joint: jointGripper
gripper_mimic_joints: []    # one moving jaw
gripper_open: -1.55         # jointGripper: 0 = closed, -1.571 = fully open (79 mm jaw gap); nearly fully open, as the ground-truth grasps (up to 74 mm wide) need
gripper_closed: 0.0
gripper_stiffness: 40.0
gripper_damping: 2.0
gripper_effort_limit: 20.0
grasp_body: link06
gripper_name: z1           # ground-truth grasps: assets/usd/objects/<object>/grasps_z1.npz
# The body as the scripted oracle's planner sees it (gamma_newton/eval/oracle_policy.py).
planner:
  footprint: [0.45, 0.70, 0.30]   # [m] floor rectangle: ahead of / behind the base origin, half width (hips, rear legs)
  # [m] parts as boxes in the base frame, [front, rear, half width, bottom, top] above the floor, from the
  # collision shapes at the standing pose with the arm stowed (docs/ASSETS.md): trunk + legs (to the hips' top,
  # 0.540), and the arm's column up from the Z1 base (stowed arm x 0.01-0.40, y -0.04..0.10, up to 1.12).
  robot_boxes: [[0.42, 0.67, 0.24, 0.03, 0.545], [0.41, 0.0, 0.11, 0.545, 2.0]]
  arm_link_radius: null   # not checked: the Z1 reaches down onto the top from the trunk
# Grasp frame (shared by the robot's gripper pose and every grasp pose): origin at grasp_offset in
# grasp_body, x = approach axis (fingers point along +x), y = closing axis, z = x cross y.
gripper_geometry:
  max_opening: 0.079        # jaw gap fully open [m]
  finger_depth: 0.079       # finger length along the approach axis [m]
  finger_width: 0.072       # finger extent along the grasp frame's z [m]
  finger_thickness: 0.027   # finger extent along the closing axis [m]
  palm_depth: 0.077         # gripper body behind the fingers, along the approach axis [m]
  palm_width: 0.069         # along the closing axis [m]
  palm_height: 0.082        # along z [m]
  tip_to_grasp: 0.030       # grasp point sits this far behind the fingertips [m]
# The grasp frame sits midway between the open jaws (the Z1's fixed jaw's inner face is at y = -0.009,
# the moving one opens to y = +0.070), 3 cm behind the fingertips: there the symmetric two-finger model
# of the predictors and the ground truth matches the real, one-sided gripper (docs/ASSETS.md).
grasp_offset: [0.170, 0.0305, 0.0]
cameras:
  gripper:
    # Intel RealSense D415 depth (the paper's gripper camera): 65 x 40 deg depth FOV.
    model: Intel RealSense D415
    body: link06
    pos: [0.05, 0.0, 0.09]       # on a bracket 5 cm above the gripper (its top is at z = 0.0425)
    forward: [0.966, 0.0, -0.259]   # along the approach axis (+x), pitched 15 deg down so the fingertips show
    up: [0.0, 0.0, 1.0]
    width: 64
    height: 64
    hfov_deg: 65.0
    vfov_deg: 40.0
    min_range: 0.05            # real D415 min-Z is ~0.16 m at 424x240; kept low so the fingers show
    max_range: 10.0
  head:
    # Azure Kinect DK depth, NFOV unbinned mode (the paper's head camera): 75 x 65 deg, 0.5-3.86 m.
    model: Azure Kinect DK (NFOV unbinned)
    body: trunk
    pos: [0.495, 0.0, 0.03]       # front of the B1 head
    forward: [0.940, 0.0, -0.342]   # pitched down 20 deg
    up: [0.0, 0.0, 1.0]
    width: 64
    height: 64
    hfov_deg: 75.0
    vfov_deg: 65.0
    min_range: 0.5
    max_range: 3.86
expected_mass:
  b1: 62.6          # Unitree's published B1 mass (ASSETS.md); the per-link b1.urdf values sum to 59.65
  z1_with_gripper: 5.22   # arm 4.42 + gripper 0.80
