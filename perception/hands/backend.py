"""The 2D hand-landmark backend interface and its registry (config name -> factory).

A backend finds one hand's 21 landmarks (MediaPipe joint order, pixels) in every frame of one
view. ``track_hands`` calls ``detect`` once per view, with ``view`` "left" or "right", and
lifts the two answers to 3D itself, so a backend knows nothing of stereo geometry.

Plugging in a learned backend (for example HaMeR on a GPU): write a class with ``detect`` and
``close`` (the ``HandBackend`` protocol) in its own module, importing torch and its weights
inside the constructor, never at module top; then ``register_backend("hamer", factory)``
where ``factory(options)`` builds it from the ``hands:`` options of the perception config. If
its dependencies clash with the core venv, run it as a worker like ``mediapipe`` does
(``client.HandWorker`` with another venv's Python and a detector added to ``worker.py``).
HaMeR's 3D MANO joints are not needed: its 2D keypoints in both views go through the same
triangulation as MediaPipe's.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from perception.hands.errors import HandTrackingError
from perception.hands.interface import NUM_LANDMARKS, HandBackend, View, check_options

__all__ = [
    "BACKENDS",
    "NUM_LANDMARKS",
    "HandBackend",
    "View",
    "check_options",
    "make_backend",
    "register_backend",
]

BackendFactory = Callable[[Mapping[str, Any]], HandBackend]


def _mediapipe(options: Mapping[str, Any]) -> HandBackend:
    from perception.hands.mediapipe_backend import MediaPipeBackend

    return MediaPipeBackend(options)


def _synthetic(options: Mapping[str, Any]) -> HandBackend:
    from perception.hands.synthetic import SyntheticBackend

    return SyntheticBackend(options)


BACKENDS: dict[str, BackendFactory] = {"mediapipe": _mediapipe, "synthetic": _synthetic}


def register_backend(name: str, factory: BackendFactory) -> None:
    """Make ``factory`` available as ``track_hands(..., backend=name)``."""
    if name in BACKENDS:
        raise HandTrackingError(f"hand backend {name!r} is already registered")
    BACKENDS[name] = factory


def make_backend(name: str, options: Mapping[str, Any]) -> HandBackend:
    if name not in BACKENDS:
        raise HandTrackingError(
            f"unknown hand backend {name!r}; valid: {', '.join(sorted(BACKENDS))}"
        )
    return BACKENDS[name](options)
