# ReachMM baseline (the default): the paper's form (reward=reach_paper) with the terms of reward=o2g
# that are not GAMMA's own, at the same weights, so that the comparison stays fair: a call near the
# target pays less than a call on a ground-truth grasp. (grasp_success reads the fused grasps, which
# ReachMM does not have.)
defaults:
  - reach_paper
  - _self_
name: reach
terms:
  success: {weight: 2.0, params: {radius: "${task.success_radius}"}}
  ground_truth_grasp: {weight: 10.0}
