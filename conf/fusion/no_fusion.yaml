# The paper's "GAMMA without fusion" ablation: per-frame grasps only, no merging, no clusters.
defaults:
  - gamma
enabled: false
