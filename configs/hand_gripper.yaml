# Hand keypoints to Panda TCP (retarget/hand_gripper.py). Lengths in metres, angles in radians.
format_version: 1
# Which hand the keypoints are of: it sets the sign of the palm normal.
handedness: right
# Calibration: the TCP in the frame mapped from the hand (grasp point, approach z, closing y),
# as a translation and a rotation vector (axis * angle).
offset_position_m: [0.0, 0.0, 0.0]
offset_rotvec_rad: [0.0, 0.0, 0.0]
# Below this thumb-index tip separation the closing axis falls back to the palm's lateral axis.
min_pinch_separation_m: 0.005
