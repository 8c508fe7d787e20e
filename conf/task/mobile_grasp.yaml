# The GAMMA task: approach the target at p_goal and call the grasp (paper Sec. V).
defaults:
  - task_schema
grasp_every: 10            # grasp prediction + fusion every 10 policy steps (paper)
grasp_frame: base          # S_grasp, goal and gripper pose in the robot's trunk frame; gripper: S_grasp and goal
                           # relative to the gripper's grasp frame (the gripper's error to each grasp), world
grasp_relative_features: true    # true: each S_grasp point also holds its grasp relative to the gripper
                           # (position, 6D rotation): the gripper's error to each grasp, which the PointNet's
                           # max-pool over trunk-frame poses does not give the policy (docs/RESULTS.md)
state: [arm_q, gripper_q, base_velocity_body, goal_in_frame, gripper_position_in_frame, gripper_rotation_6d,
        previous_actions, episode_progress]   # the state vector's terms in order (mdp/observations.py)
privileged: []             # simulator knowledge for the critic only, e.g. [gt_grasp_errors] with
                           # 'train.runner.obs_groups.critic=[state,grasp,depth,privileged]' (envs/gamma_env.py)
reach_score: 0.1           # S_reach fallback score (paper)
depth_scale: 4.0           # depth observations in units of 4 m
grasp_action_threshold: 0.0  # gripper action > 0 calls the grasp
terminations: [grasp_call, time_out]   # what ends an episode (mdp/terminations.py): the grasp call, t_max
success_radius: 0.15       # success: end-effector within 0.15 m of the target's current centre at the grasp call (paper)
gaze_distance: 0.15        # GazeSR (paper)
gaze_angle_deg: 10.0
grasp_sr_tolerance: [0.10, 10.0]   # GraspSR (paper)
stats_window: 256
call_diagnosis: false      # evaluation: the fused set's precision at each grasp call (tools/eval.py turns it on)
lift:                      # LiftSR (not in the paper): tools/eval.py turns it on
  enabled: false           # training: the episode ends at the grasp call
  height: 0.10             # close the gripper, lift 10 cm ...
  close_steps: 25          # 0.5 s closing
  lift_steps: 50           # 1 s lifting
  hold_steps: 25           # 0.5 s holding
  min_rise: 0.05           # ... held = the target rose at least 5 cm
curriculum:                # not in the paper: spawn curriculum of training; evaluation plays the stored spawns
  enabled: true            # false: every episode spawns as the task does (scene.robot_distance, any heading)
  levels: 5                # level 4 is the task's own spawn; a success moves a world up a level, a failure down
  start_distance: [0.7, 1.1]   # level 0: base 0.7-1.1 m from the target ...
  start_heading_deg: 30.0      # ... facing it within +-30 deg
