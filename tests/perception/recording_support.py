"""What the slow perception tests share: the rendered recording's motion, seed and cup."""

from pathlib import Path

SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
MOTION, SEED, CUP = "lift_place", 3, "blue_cup"  # seed 3 was never used to tune the tracker
