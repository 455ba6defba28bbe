"""`python -m ros2_fallback ...` is `ros2 ...`."""

import sys

from ros2_fallback.cli import main

sys.exit(main())
