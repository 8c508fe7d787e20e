# GAMMA's reward (the default): the paper's o2g (reward=o2g_paper) with lining up a grasp as the
# optimum. Differences from the paper's form, each for the reason beside it:
defaults:
  - o2g_paper
  - _self_
name: o2g
terms:
  o2g:
    weight: 1.0
    params:
      gg_scale: 100.0       # r_gg x 100, as the authors' own configuration: at x 1 lining up 30 deg is
                            # worth about 0.03 of return, less than one more step of waiting
      sigma_horizon: 100    # sigma's t_max [policy steps]: calls come after about 60 steps, where the
                            # episode's 1000 would hold sigma at 0.38-0.39, never reaching its grasping phase
  success: {weight: 2.0, params: {radius: "${task.success_radius}"}}  # a call near the target still pays, but less than ...
  grasp_success: {weight: 4.0, params: {distance: 0.10, angle_deg: 10.0}}  # ... a call on a valid fused
                            # grasp in position and orientation (GraspSR's tolerances), and less than ...
  ground_truth_grasp: {weight: 10.0}  # ... a call on a ground-truth grasp (GraspSR itself; the simulator's
                            # annotation, never observed): paying fused grasps alone, GraspSR fell with
                            # their precision as training went on (docs/RESULTS.md)
