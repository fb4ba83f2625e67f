"""bt-gripper: run YAML behaviour trees on the tactile gripper cell (``python main.py --help``)."""

import sys

from bt_gripper.cli import main

if __name__ == "__main__":
    sys.exit(main())
