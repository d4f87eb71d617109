"""Franka Emika Panda constants, in one place.

Kinematics are Franka's published modified (Craig) Denavit-Hartenberg parameters; limits are
from Franka's robot and interface specification (Panda, not FR3). Every other module reads the
Panda's numbers from here.
"""

from __future__ import annotations

import numpy as np

from demobridge_env.paths import assets_dir

PANDA_DIR = assets_dir() / "robots" / "panda"
PANDA_XML = PANDA_DIR / "panda.xml"
SPHERES_YAML = PANDA_DIR / "collision_spheres.yaml"

NUM_JOINTS = 7

# Modified DH rows (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) for joints 1..7, then the flange.
# Frame i = Frame_{i-1} * RotX(alpha) * TransX(a) * RotZ(theta_i) * TransZ(d).
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0])
DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0.0])

# Joint limits (rad, rad/s, rad/s^2, Nm).
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
DQ_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
DDQ_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

# A comfortable ready posture (the libfranka "home").
Q_HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

# Gripper: two fingers on a coupled slide, each 0..40 mm, so a 0..80 mm opening.
FINGER_MAX_M = 0.04
GRIPPER_MAX_OPENING_M = 2 * FINGER_MAX_M
# Tool centre point: between the finger pads, this far along the flange z-axis.
FLANGE_TO_TCP_M = 0.1034
# The hand is mounted rotated -45 degrees about the flange z-axis.
HAND_YAW_RAD = -np.pi / 4

# Names in the MJCF (scene objects may not reuse them). Link bodies are "link0".."link7", "hand".
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, NUM_JOINTS + 1))
LINK_NAMES = ("link0", *(f"link{i}" for i in range(1, NUM_JOINTS + 1)), "hand")
FINGER_JOINT_NAMES = ("finger_joint1", "finger_joint2")
FINGER_BODY_NAMES = ("left_finger", "right_finger")
ACTUATOR_NAMES = (*(f"actuator{i}" for i in range(1, NUM_JOINTS + 1)), "gripper")
FLANGE_SITE = "flange"
TCP_SITE = "tcp"
