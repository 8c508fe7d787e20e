# Boston Dynamics Spot (legs held in the standing pose, base driven in SE(2)) + Spot Arm and its
# gripper. The asset and the numbers' sources: assets/usd/spot/README.md and docs/ASSETS.md.
defaults:
  - robot_schema
name: spot
usd: assets/usd/spot/spot.usda
base_body: body
base_height: 0.463458       # body origin above the floor with the feet on it (asset customData)
base_max_lin_vel: 1.0       # [m/s] (Spot's published top speed is 1.6 m/s)
base_max_lat_vel: 1.0       # [m/s] legged: lateral steps at the forward speed
base_max_yaw_rate: 1.0      # [rad/s]
base_drive_kd: 2500.0       # velocity drive of the D6 x/y joint [N s/m]: b1z1's gain per kg (16 ms time constant at 40.5 kg)
base_drive_kd_yaw: 1140.0   # [N m s/rad]: b1z1's gain per yaw inertia (4.93 kg m^2 about the base axis at arm_init, b1z1 6.48)
arm_joints: [arm_sh0, arm_sh1, arm_el0, arm_el1, arm_wr0, arm_wr1]
arm_init: [0.0, -0.9, 1.5, 0.0, -0.1, 0.0]    # arm raised, gripper pitched 29 deg down (pitch = q_sh1 + q_el0 + q_wr0): grasp point 1.07 m ahead of the base origin, 0.67 m high
arm_stow: [0.0, -3.1, 3.0, 0.0, 0.1, 0.0]     # folded over the body as Spot stows it (Menagerie's home: sh1 -3.14, el0 3.06), 0.04 rad off the shoulder limit; the jaws end 0.13 m past the body's front, 0.80 m high
arm_action_scale: 0.05      # [rad per policy step at |a| = 1]
# PD gains: at arm_init the arm sags 0.026 / 0.028 rad at the shoulder pitch / elbow under gravity (b1z1: 0.013 / 0.026).
arm_stiffness: [400.0, 900.0, 500.0, 150.0, 150.0, 60.0]
arm_damping: [20.0, 45.0, 25.0, 7.5, 7.5, 3.0]
arm_effort_limit: [90.0, 90.0, 60.0, 30.0, 30.0, 30.0]   # assumptions sized from the published payload (docs/ASSETS.md)
arm_armature: 0.02
gripper_joint: arm_f1x
gripper_mimic_joints: []    # one moving jaw
gripper_open: -1.0          # arm_f1x: 0 = closed, -1.57 = fully open; at -1.0 the jaws are 0.10 m apart at the grasp point
gripper_closed: 0.0
gripper_stiffness: 40.0
gripper_damping: 2.0
gripper_effort_limit: 15.0
grasp_body: arm_link_wr1
gripper_name: spot          # ground-truth grasps: assets/usd/objects/<object>/grasps_spot.npz
# The body as the scripted oracle's planner sees it (gamma_newton/eval/oracle_policy.py).
planner:
  footprint: [0.46, 0.64, 0.24]   # [m] floor rectangle: ahead of / behind the base origin, half width (body and legs)
  # [m] parts as boxes in the base frame, [front, rear, half width, bottom, top] above the floor, from the
  # collision shapes at the standing pose with the arm stowed (docs/ASSETS.md): body + legs (x -0.634..0.452,
  # |y| <= 0.233, up to the body's top, 0.567), and the stowed arm over it (x -0.085..0.583, |y| <= 0.106, up to 0.909).
  robot_boxes: [[0.46, 0.64, 0.24, 0.04, 0.57], [0.59, 0.09, 0.11, 0.57, 0.91]]
  arm_link_radius: null   # not checked
  arm_gain: 0.2           # share of the IK's joint error the oracle's arm targets integrate per step (oracle.arm_gain 0.5):
                          # at 0.5 the shoulder pitch (900 N m/rad, damping ratio ~0.4 with the arm out) swung +-0.1 rad about the grasp
  arm_step: 0.03          # [rad] the oracle's arm targets change by at most this per policy step (null: oracle.arm_lead, 0.15, with the
                          # action's 0.05): the 2.2 rad swing out of the stow pose at 1.5 rad/s; at 2.5 rad/s 2 of the first 8 missed, not 0
  transit_height: 0.2     # [m] the oracle's transit waypoint above the pre-grasp (oracle.transit_height 0): 86.0 % against 83.0 %
                          # on the first 200 non-cluttered episodes, 4 fewer stalls (docs/ASSETS.md)
# Grasp frame (shared by the robot's gripper pose and every grasp pose): origin at grasp_offset in
# grasp_body, x = approach axis (jaws point along +x), y = closing axis, z = x cross y. The asset turns
# Menagerie's wrist frame so that its y is the jaw's closing axis with the moving jaw on +y.
gripper_geometry:
  max_opening: 0.100        # jaw gap at the grasp point with the gripper open (-1.0 rad) [m]
  finger_depth: 0.090       # fixed jaw length along the approach axis [m]
  finger_width: 0.085       # jaw extent along the grasp frame's z [m]
  finger_thickness: 0.025   # jaw extent along the closing axis [m]
  palm_depth: 0.090         # wrist body behind the jaws, along the approach axis [m]
  palm_width: 0.099         # along the closing axis [m]
  palm_height: 0.084        # along z [m]
  tip_to_grasp: 0.030       # grasp point sits this far behind the fixed jaw's tip [m]
# The grasp frame sits midway between the open jaws (the fixed jaw's inner face is at y = -0.0356, the
# moving jaw's is 0.10 m above it at the grasp point), 3 cm behind the fixed jaw's tip (x = 0.236).
grasp_offset: [0.206, 0.0144, 0.0]
cameras:
  gripper:
    # Intel RealSense D415 depth (the paper's gripper camera): 65 x 40 deg depth FOV. Mounted where
    # Spot's own gripper camera is, in the palm between the jaws, looking out along the approach axis.
    model: Intel RealSense D415
    body: arm_link_wr1
    pos: [0.15, 0.0144, 0.0]
    forward: [1.0, 0.0, 0.0]
    up: [0.0, 1.0, 0.0]        # the moving jaw's side
    width: 64
    height: 64
    hfov_deg: 65.0
    vfov_deg: 40.0
    min_range: 0.05            # as b1z1's, below the real D415's ~0.16 m min-Z (the jaws lie outside this view)
    max_range: 10.0
  head:
    # Azure Kinect DK depth, NFOV unbinned mode (the paper's head camera): 75 x 65 deg, 0.5-3.86 m.
    model: Azure Kinect DK (NFOV unbinned)
    body: body
    pos: [0.46, 0.0, 0.02]        # front of the body, where Spot's front stereo pair sits
    forward: [0.940, 0.0, -0.342]   # pitched down 20 deg
    up: [0.0, 0.0, 1.0]
    width: 64
    height: 64
    hfov_deg: 75.0
    vfov_deg: 65.0
    min_range: 0.5
    max_range: 3.86
expected_mass:
  spot: 32.5                  # Boston Dynamics' net weight of Spot (SDK robot specifications)
  spot_arm_with_gripper: 8.0  # Boston Dynamics' Spot Arm weight
