defaults:
  - cluttered
  - _self_
name: non_cluttered
num_clutter: 0
