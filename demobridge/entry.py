"""The ``demobridge`` command's entry point: Ctrl-C at any moment, even while the command's
modules are still importing, ends with one line and exit status 130, never a traceback."""

from __future__ import annotations

import sys

from demobridge.interrupt import INTERRUPTED


def run() -> int:
    try:
        from demobridge.cli import main  # imports MuJoCo and Gymnasium: seconds on a cold start
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
    return main()
