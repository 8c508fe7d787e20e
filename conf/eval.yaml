# tools/eval.py: a trained policy (checkpoint=PATH) or the scripted oracle (policy=oracle) on a fixed
# episode set (episodes=non_cluttered|cluttered, from episodes/<robot>/<set>.npz).
#   python tools/eval.py checkpoint=outputs/.../model_1499.pt episodes=cluttered
#   python tools/eval.py policy=oracle episodes=non_cluttered eval.num_episodes=100
# With a checkpoint, the task (robot, reward, fusion, perception, grasp predictor) is the run's own
# (its train_config.yaml); device, seed, eval.*, task.lift and task.call_diagnosis come from here.
defaults:
  - train
  - _self_
  - override hydra/job_logging: disabled
checkpoint: null
policy: null              # oracle: the scripted IK policy (gamma_newton/eval/oracle_policy.py)
episodes: non_cluttered
eval:
  num_episodes: null      # N episodes from first_episode on (null = to the end of the set)
  first_episode: 0        # where they start: with num_episodes, a shard of the set for one job
  targets: null           # only the episodes with these targets, e.g. [teddy] (null = all)
  out: null               # null = the Hydra run folder
  method: null            # name in the results row; null = from the run (GAMMA, ReachMM, GAMMA w/o fusion)
  max_steps: null
  max_wall_s: null        # [s] stop playing after this long and write the finished episodes (complete: false)
  one_world_per_episode: null   # a world per episode (true), per scene playing its rounds in turn (false); null: true on CUDA
  grasp_predictor: null    # a checkpoint played with conf/grasp/<name>.yaml instead of its run's predictor (oracle: the ground truth)
  run_overrides: []        # key=value changes to the checkpoint's run config: 'eval.run_overrides=["perception.roi_max_range=null"]'
task:
  call_diagnosis: true    # the fused set's precision against the ground truth at each grasp call
  lift:
    enabled: true         # LiftSR: close, lift 10 cm, hold, check
hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
oracle:                   # the scripted IK oracle (policy=oracle); gamma_newton/eval/oracle_policy.py documents each
  num_candidates: 192     # ground-truth grasps tried per episode
  standoff: 0.6           # [m] least base-to-grasp distance of the IK's initial guess
  edge_margin: 0.08       # [m] least standoff of the guess beyond where the ray behind the grasp leaves the top
  box_margin: 0.03        # [m] robot.planner.robot_boxes vs the receptacle's collision boxes
  guess_step: 0.04        # [m] standoffs tried for the IK's initial guess, poses checked along the drive's last leg
  guess_steps: 20
  entry_steps: 40         # up to 1.56 m behind the plan
  entry_clearance: 0.05   # [m] the last leg's entry and the drive's path: the turning footprint this far off the top and the obstacles
  base_weight: 0.1        # IK weight of the base columns (the arm does most of the motion)
  table_clearance: 0.005  # [m] fingers' lowest point above the receptacle top
  max_lift: 0.03          # [m] a grasp whose fingers reach at most this below the clearance is raised by that much
  max_upward: 0.3         # largest upward component of the approach axis
  ik_tolerance: [0.01, 3.0]        # [m, deg] plan converged
  transit_height: 0.0     # [m] transit waypoint above the pre-grasp pose (0: the arm goes straight to the pre-grasp)
  detour_margin: 0.05     # [m] the drive's path turns this far outside the turning disc it keeps clear
  arm_lead: 0.15          # [rad] an arm target leads its joint by at most this
  pregrasp_offset: 0.2    # [m] backed off along the approach axis
  short_pregrasp_offset: 0.1   # [m] the pre-grasp offset where the one at pregrasp_offset is out of reach
  approach_steps: 40      # policy steps of the final approach
  base_tolerance: [0.03, 3.0]      # [m, deg]
  steer_distance: 0.05    # [m] a base without sideways motion (robot.base_max_lat_vel = 0) heads for its aim while farther
  steer_lookahead: 0.3    # [m] ... and steers back onto the last leg's line over this distance
  transit_tolerance: [0.04, 10.0]  # [m, deg]
  pregrasp_tolerance: [0.02, 5.0]  # [m, deg]
  call_tolerance: [0.015, 5.0]     # [m, deg] the grasp is called this close to the grasp
  phase_timeout: [540, 60, 150, 150]   # steps: drive, transit, pregrasp, approach (with the lift's 100: the 1000 of an episode)
  max_replans: 2          # plans again after the arm stalled in the pre-grasp or the approach, away from the stalled grasps
  stall_steps: 40         # steps without stall_progress towards the phase's goal (the approach: the grasp) ...
  stall_progress: 0.01    # [m]
  stall_distance: 0.05    # [m] ... while farther than this from it
  replan_exclusion: 0.05  # [m] candidates this near a stalled grasp (target frame) rank after all others
  retreat: [0.15, 0.10]   # [m, m] after a stall the gripper backs out along its approach and rises, then the arm folds
  height_cost: 10.0       # [1/m] plan cost of grasp height above the target's middle
  base_gain: 2.0          # [1/s]
  arm_gain: 0.5
  ik_kernel: true         # every IK solve as one Warp kernel launch (the torch solve, its reference, issues ~2,100 operators per iteration)
  cuda_graph: true        # without ik_kernel: replay the per-step arm IK and the replans' IK as CUDA graphs (eager on the CPU, or if capture fails)
