"""What a hand backend is (``HandBackend``: ``detect`` and ``close``) and what every backend
shares: the landmark count, the view names and the options check. The registry
(``perception.hands.backend``) imports the backends; the backends import only this."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from perception.hands.errors import HandTrackingError

View = Literal["left", "right"]
NUM_LANDMARKS = 21
# MediaPipe's kinematic tree: the parent of every joint but the wrist (joint 0) ...
PARENTS = np.array([0, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19])
# ... and its 20 bones as (parent, child), in child order.
BONES: tuple[tuple[int, int], ...] = tuple((int(PARENTS[c]), c) for c in range(1, NUM_LANDMARKS))


class HandBackend(Protocol):
    """Finds one hand in each frame of a view."""

    def detect(
        self, frames: Iterable[NDArray[np.uint8]], view: View
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Landmarks ``(T, 21, 2)`` px (NaN where not found) and ``(T,)`` found, for the
        ``(H, W, 3)`` uint8 RGB ``frames`` of ``view``. Tracking state starts fresh."""
        ...

    def close(self) -> None:
        """Release what the backend holds (worker processes, GPU memory)."""
        ...


def check_options(backend: str, options: Mapping[str, Any], valid: Iterable[str]) -> None:
    """Raise listing every unknown key of ``options`` and the valid ones."""
    allowed = set(valid)
    unknown = sorted(str(k) for k in options if k not in allowed)
    if unknown:
        raise HandTrackingError(
            f"unknown {backend} hand option(s) {', '.join(unknown)}; "
            f"valid: {', '.join(sorted(allowed))}"
        )
