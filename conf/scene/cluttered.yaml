defaults:
  - scene_schema
name: cluttered
objects: [bottle, bread, can, cereal, lemon, milk, mug, duck, teddy]   # household objects of assets/usd/objects; ["*"] = all shipped
num_clutter: 10       # "approximately 10 objects on each receptacle" (paper, Sec. VI)
receptacle_kinds: [table, counter, shelf]
receptacle_height: [0.4, 1.0]
receptacle_size_x: [0.6, 1.2]
receptacle_size_y: [0.45, 0.8]
num_obstacles: [0, 3]
obstacle_size: [0.15, 0.45]
obstacle_height: [0.2, 0.8]
robot_distance: [1.0, 3.0]
robot_clearance: 0.55
object_gap: 0.01
edge_margin: 0.03
drop_height: 0.005
episodes_per_world: 8
