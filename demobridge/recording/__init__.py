"""Rendered stereo test recordings of hand demonstrations, with their ground truth."""

from demobridge.recording.render import MOTIONS, Truth, render_recording

__all__ = ["MOTIONS", "Truth", "render_recording"]
