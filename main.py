"""bt-gripper: run YAML behaviour trees on the tactile gripper cell (``python main.py --help``)."""

import sys

from bt_gripper.interrupts import Interrupted, raise_on_signals

raise_on_signals()  # before the heavy imports: a signal from here on exits 130/143, quietly


def _main() -> int:
    try:
        from bt_gripper.cli import main

        return main()
    except Interrupted as exc:
        print(f"interrupted ({exc})", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(_main())
