# Antipodal pairs in the gripper camera's RoI (the weight-free stand-in for GSNet).
defaults:
  - antipodal_schema
name: antipodal
capacity: 256           # 64 anchors x 4 approach directions
friction: 0.5           # the ground truth's mu; contour normals (perception.contour_normals) make it usable from one view
num_angles: 4
approach_spread_deg: 45.0
min_width: 0.005
clearance: 0.003
contact_offsets: [0.0, 0.01, 0.02, 0.025]   # as the ground truth: contacts nearer the fingertips for low objects
crease_angle_deg: 20.0  # [deg] drop pairs across a box's edges (contour contacts next to a flat face not
                        # perpendicular to the closing axis); null: no crease test. The box-like objects'
                        # precision rises with it, the round ones' holds (docs/PERCEPTION.md)
face_radius: 0.03       # [m] the crease test's neighbourhood of a contact
planar_angle_deg: 2.0   # [deg] face normals this close make a flat face (a cylinder at 2 mm per pixel turns 4 deg a pixel)
silhouette_inset: 1.0   # a pair is taken only when width + this many pixel spacings at each contour contact fits
                        # the opening: the surface reaches up to a pixel past a silhouette pixel, so a mug's
                        # 8.2 cm body reads 6-7 cm; 0: the width alone (docs/PERCEPTION.md)
