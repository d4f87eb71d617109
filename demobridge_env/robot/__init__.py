"""The Franka Panda: its constants, MJCF, collision-sphere table and kinematics."""
