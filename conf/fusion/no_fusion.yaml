# The paper's "GAMMA without fusion" ablation: per-frame grasps only, no merging, no clusters.
defaults:
  - gamma
enabled: false
predict_every: 1           # the paper's ablation "predicts grasp poses for every frame": each frame's own grasps
