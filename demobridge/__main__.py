import sys

from demobridge.entry import run

sys.exit(run())
