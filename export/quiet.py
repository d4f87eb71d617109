"""Keep LeRobot's expected, harmless noise out of our users' output, and nothing else.

- torchcodec ships without FFmpeg libraries; on a machine without system FFmpeg LeRobot logs the
  whole dlopen traceback (``lerobot.utils.import_utils``, WARNING) and falls back to PyAV, which
  bundles its own decoders. Only that one message is dropped.
- SVT-AV1 prints its configuration banner at every episode; ``SVT_LOG=1`` keeps its errors.
- ``datasets`` shows a "Map" progress bar inside each ``save_episode``.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator

_FALLBACK_LOGGER = "lerobot.utils.import_utils"
_FALLBACK_MARKERS = (
    "'torchcodec' is installed but cannot be loaded",
    "'torchcodec' is not available in your platform",
)


class _TorchcodecFallbackFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not any(marker in message for marker in _FALLBACK_MARKERS)


def silence_torchcodec_fallback() -> None:
    """Drop LeRobot's torchcodec→PyAV fallback warning (idempotent)."""
    logger = logging.getLogger(_FALLBACK_LOGGER)
    if not any(isinstance(f, _TorchcodecFallbackFilter) for f in logger.filters):
        logger.addFilter(_TorchcodecFallbackFilter())


@contextlib.contextmanager
def quiet_encoding() -> Iterator[None]:
    """Around an export: no SVT-AV1 banner, no ``datasets`` progress bars."""
    os.environ.setdefault("SVT_LOG", "1")  # read by SVT-AV1 when an encoder starts
    with no_progress_bars():
        yield


@contextlib.contextmanager
def no_progress_bars() -> Iterator[None]:
    """No ``datasets`` progress bars inside (LeRobot's own loaders switch them back on)."""
    import datasets

    was_disabled = datasets.are_progress_bars_disabled()
    datasets.disable_progress_bars()
    try:
        yield
    finally:
        if not was_disabled:
            datasets.enable_progress_bars()
