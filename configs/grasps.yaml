# Antipodal grasp candidates (retarget/grasps). Lengths in metres, angles in radians.
format_version: 1
num_surface_samples: 250      # surface samples per round that cast a ray for a second contact
max_surface_samples: 2000     # more rounds while fewer than max_candidates grasps clear the object
num_approaches: 12            # TCP frames turned about each pair's closing axis
friction_coefficient: 0.5     # friction cone half-angle atan(mu) for the antipodal test
min_width_m: 0.004
finger_clearance_m: 0.004     # per finger when open: opening = width + 2 * clearance
surface_nudge_m: 0.0005       # how far along the normal "outside the other parts" is tested
finger_spacing_m: 0.003       # spacing of the surface points tested on the fingers
hand_spacing_m: 0.006         # ... and on the hand and link7
table_clearance_m: 0.003      # the open gripper's lowest point above the table
angle_weight_m_per_rad: 0.05  # ranking: metres of position error worth one radian of approach
closing_weight_m_per_rad: 0.01
max_candidates: 64
cache: true                   # object-frame grasps of mesh objects in $DEMOBRIDGE_CACHE/grasps
