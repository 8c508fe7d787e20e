# Fetch (differential base driven in SE(2), torso lift and head held) + its 7-DoF arm and parallel
# gripper, authored from primitives. The asset and the numbers' sources: assets/usd/fetch/README.md
# and docs/ASSETS.md.
defaults:
  - robot_schema
name: fetch
usd: assets/usd/fetch/fetch.usda
base_body: base_link
base_height: 0.0            # base_link's origin is on the floor, as on Fetch (asset customData)
base_max_lin_vel: 1.0       # [m/s] (Fetch's published top speed is 1.0 m/s)
base_max_lat_vel: 0.0       # [m/s] differential drive: no sideways motion, the D6 base's lateral drive holds it at rest
base_max_yaw_rate: 1.0      # [rad/s]
base_drive_kd: 7000.0       # velocity drive of the D6 x/y joint [N s/m]: b1z1's gain per kg (16 ms time constant at 113.4 kg)
base_drive_kd_yaw: 1930.0   # [N m s/rad]: b1z1's gain per yaw inertia (8.33 kg m^2 about the base axis at arm_init, b1z1 6.48)
# The torso lift is held at 0.20 m and the head at pan 0, tilt 0.45 rad (asset customData
# gamma:held_joints; tools/build_fetch.py --torso-lift/--head-pan/--head-tilt): the action space is
# the paper's Fetch's (base velocity, arm joint residuals, gripper switch). Shoulder at 0.99 m.
arm_joints: [shoulder_pan_joint, shoulder_lift_joint, upperarm_roll_joint, elbow_flex_joint, forearm_roll_joint,
             wrist_flex_joint, wrist_roll_joint]
arm_init: [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]   # upper arm level, gripper pitched 29 deg down (pitch = lift + elbow + wrist flex): grasp point 1.05 m ahead of the base origin, 0.69 m high, the arm below the head camera
arm_stow: [1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0]   # Fetch's tucked pose (the arm folded beside the torso, over the base)
arm_action_scale: 0.05      # [rad per policy step at |a| = 1]
# PD gains: at arm_init the arm sags 0.017 / 0.023 rad at the shoulder lift / elbow under gravity (b1z1: 0.013 / 0.026).
# The shoulder pan, which swings the whole arm on its 33.8 N m, is damped near critical (an arm target stopping at
# its limit does not overshoot it); it follows a moving target at up to ~0.9 rad/s, the other joints at ~2.5-3 rad/s.
arm_stiffness: [600.0, 3000.0, 800.0, 800.0, 300.0, 300.0, 100.0]
arm_damping: [100.0, 160.0, 40.0, 40.0, 15.0, 15.0, 5.0]
arm_effort_limit: [33.8, 131.8, 76.9, 66.2, 29.4, 25.7, 7.4]   # assumptions sized from the arm's weight and a 6 kg load (docs/ASSETS.md)
arm_armature: 0.02
gripper_joint: l_gripper_finger_joint   # the finger on the grasp frame's +y
gripper_mimic_joints: [r_gripper_finger_joint]   # the other finger follows it: the one gripper command drives both
gripper_open: 0.05          # [m] each finger: 0 = closed, 0.05 = fully open (0.10 m between the pads)
gripper_closed: 0.0
gripper_stiffness: 2000.0   # [N/m]
gripper_damping: 100.0      # [N s/m]
gripper_effort_limit: 60.0  # [N] per finger (assumption)
grasp_body: wrist_roll_link   # the gripper_link (fixed at 0.16645 m along x) is part of it
gripper_name: fetch         # ground-truth grasps: assets/usd/objects/<object>/grasps_fetch.npz
# The body as the scripted oracle's planner sees it (gamma_newton/eval/oracle_policy.py).
planner:
  footprint: [0.28, 0.28, 0.28]   # [m] floor rectangle: ahead of / behind the base origin, half width (the round base)
  # [m] parts as boxes in the base frame, [front, rear, half width, bottom, top] above the floor, from the
  # collision shapes with the arm stowed (docs/ASSETS.md): the round base (r 0.28, up to 0.35), and over it the
  # torso (x -0.207..0.023), the tilted head (to x 0.22, up to 1.31) and the tucked arm (|y| <= 0.23).
  robot_boxes: [[0.28, 0.28, 0.28, 0.03, 0.35], [0.23, 0.21, 0.23, 0.35, 1.31]]
  arm_link_radius: 0.06   # [m] the arm links' radius (0.05-0.06 m): the arm reaches in from a shoulder below many tops
  approach_swing: 0.5     # [rad] pre-grasp IK within this of the grasp IK, joint by joint (else another branch)
  transit_height: 0.2     # [m] the oracle's transit waypoint above the pre-grasp (oracle.transit_height 0): the arm's straight
                          # joint-space line out of the tucked stow pose passed 13-17 cm below the top, outside its edge, and jammed there
  arm_gain: 0.15          # share of the IK's joint error the oracle's arm targets integrate per step (oracle.arm_gain 0.5):
                          # at 0.5 the shoulder pan (33.8 N m, damped near critical, ~0.17 s behind its target) swung +-0.1 rad about the grasp
# Grasp frame (shared by the robot's gripper pose and every grasp pose): origin at grasp_offset in
# grasp_body, x = approach axis (fingers point along +x), y = closing axis, z = x cross y.
gripper_geometry:
  max_opening: 0.100        # pad gap fully open (2 x 0.05 m) [m]
  finger_depth: 0.060       # finger pad length along the approach axis [m]
  finger_width: 0.030       # pad extent along the grasp frame's z [m]
  finger_thickness: 0.012   # pad extent along the closing axis [m]
  palm_depth: 0.091         # gripper housing behind the fingers, along the approach axis [m]
  palm_width: 0.130         # along the closing axis [m]
  palm_height: 0.060        # along z [m]
  tip_to_grasp: 0.030       # grasp point sits this far behind the fingertips [m]
# The grasp frame is Fetch's gripper_link: midway between the two pads (which close on the centre
# line), at the pads' middle, 3 cm behind the fingertips.
grasp_offset: [0.16645, 0.0, 0.0]
cameras:
  gripper:
    # Intel RealSense D415 depth (the paper's gripper camera; Fetch has none of its own): 65 x 40 deg
    # depth FOV. On top of the gripper housing, looking out along the approach axis.
    model: Intel RealSense D415
    body: wrist_roll_link
    pos: [0.125, 0.0, 0.035]
    forward: [1.0, 0.0, 0.0]
    up: [0.0, 0.0, 1.0]
    width: 64
    height: 64
    hfov_deg: 65.0
    vfov_deg: 40.0
    min_range: 0.05            # as b1z1's, below the real D415's ~0.16 m min-Z (the fingers show)
    max_range: 10.0
  head:
    # Azure Kinect DK depth, NFOV unbinned mode (the paper's head camera), in the face of Fetch's head
    # (head_tilt_link at (0.10878, 0, 1.23843) with tilt 0.45 rad; the camera 0.09 m ahead of it, 5 mm
    # before the head's front face, and 0.0225 m above, in the tilted frame): 75 x 65 deg, 0.5-3.86 m.
    model: Azure Kinect DK (NFOV unbinned)
    body: base_link
    pos: [0.1996, 0.0, 1.2195]
    forward: [0.90045, 0.0, -0.43497]   # pitched down 0.45 rad (25.8 deg) with the head tilt
    up: [0.43497, 0.0, 0.90045]
    width: 64
    height: 64
    hfov_deg: 75.0
    vfov_deg: 65.0
    min_range: 0.5
    max_range: 3.86
expected_mass:
  fetch: 113.4              # the robot weight commonly quoted from Fetch Robotics' spec sheet (docs/ASSETS.md; the base alone 70 kg)
