# ReachMM baseline in the paper's form: reach state (S_reach only), reach-progress reward and +10 at a
# call within 15 cm in any orientation; reward=reach builds on it with reward=o2g's grasp-pose terms.
defaults:
  - reward_schema
name: reach_paper
grasp_observation: reach
fused_score: mean          # D_gg and r_go are logged only (the reach reward does not read them)
terms:
  reach: {weight: 1.0}                            # decrease of the end-effector-to-target distance [m]
  success: {weight: 10.0, params: {radius: "${task.success_radius}"}}
  slack: {weight: -0.01}
  failed_call: {weight: -0.01, params: {radius: "${task.success_radius}", discount: "${train.runner.algorithm.gamma}"}}  # not in the paper:
                                                  # a missed call pays the discounted slack of the steps it skips
  force: {weight: -1.0e-4}
