# GAMMA's observe-to-grasp reward in the paper's form (Sec. V-B) on the fused grasp state. It pays
# +10 for a call within 15 cm in any orientation, so its policies reach without lining up a grasp
# (docs/RESULTS.md); reward=o2g builds on it and pays for the grasp pose.
defaults:
  - reward_schema
name: o2g_paper
grasp_observation: fused
fused_score: mean          # not the paper's 'sum': r_go and D_gg read each fused grasp's score per merged
                           # prediction; the accumulated sum made D_gg underflow and r_go grow without bound
terms:
  o2g: {weight: 1.0}                              # (1 - sigma) r_go + sigma r_gg
  success: {weight: 10.0, params: {radius: "${task.success_radius}"}} # +10 at a grasp call within 0.15 m
  slack: {weight: -0.01}                          # -1e-2 per step
  failed_call: {weight: -0.01, params: {radius: "${task.success_radius}", discount: "${train.runner.algorithm.gamma}"}}  # not in the paper:
                                                  # a missed call pays the discounted slack of the steps it skips
  force: {weight: -1.0e-4}                        # -1e-4 x contact force [N]
