"""Baselines for the task benchmark, given the true grasp and release frames (as the paper
gives its baselines): ``yoto`` (sparse keyframes, IK interpolation, no scene collision) and
``robowheel`` (dense per-frame IK, self-collision only). Both run open loop in the env."""
