"""Planner benchmarks: scene generators and the runners behind ``demobridge bench``."""
