# train.py: python train.py robot=b1z1 reward=o2g    (sweeps: python train.py -m reward=o2g,reach seed=1,2)
defaults:
  - config
  - grasp: antipodal
  - task: mobile_grasp
  - reward: o2g
  - train: ppo
  - _self_
