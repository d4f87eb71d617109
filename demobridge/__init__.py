"""DemoBridge: human hand demonstrations to physics-validated Franka Panda trajectories."""

__version__ = "0.1.0"
