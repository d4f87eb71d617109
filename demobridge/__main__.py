import sys

from demobridge.cli import main

sys.exit(main())
