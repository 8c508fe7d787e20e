defaults:
  - mujoco
  - _self_
solver: steel         # SolverSteel (experimental in Newton 1.8)
