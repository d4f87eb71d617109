"""Synthetic human hand demonstrations for the DemoBridge tasks: hand model, motion, noise."""
