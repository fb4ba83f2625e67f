"""``python -m bt_gripper`` is ``python main.py``."""

import sys

from .cli import main

sys.exit(main())
