"""``python -m drivers.emulators ur [--host 127.0.0.N]``: serve an emulated UR controller.

Prints ``ready <host> rtde=30004 dashboard=29999 script=30003`` on stdout once listening and
runs until SIGINT or SIGTERM (exit 0). A host outside 127.0.0.0/8 or a busy port: one line on
stderr, exit 2. Logging goes to stderr (``--log-level``).

With ``--control`` the process also reads commands from stdin, one per line, and answers each
with one JSON line on stdout (see :mod:`drivers.emulators.ur.remote`); end of stdin ends the
process, so an emulator never outlives the test that started it.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import Any

from drivers.emulators.loopback import require_loopback

EXIT_USAGE = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m drivers.emulators",
                                     description="Serve a device emulator on loopback.")
    sub = parser.add_subparsers(dest="device", required=True)
    ur = sub.add_parser("ur", help="a UR5e controller for ur_rtde (ports 30004, 29999, 30003)")
    ur.add_argument("--host", default="127.0.0.1", help="loopback address (127.0.0.0/8)")
    ur.add_argument("--unlock-delay-s", type=float, default=5.0,
                    help="protective stops unlock only after this long (UR: 5 s)")
    ur.add_argument("--clock", choices=["realtime", "manual"], default="realtime",
                    help="realtime: a thread advances the controller; manual: only the "
                         "control channel's step / advance_to do (a world's clock)")
    ur.add_argument("--tcp-offset", type=_six_numbers, default=None, metavar="X,Y,Z,RX,RY,RZ",
                    help="the TCP in the flange frame, m and rotation vector rad (PolyScope's "
                         "installation TCP; default: the flange)")
    ur.add_argument("--start-pose", type=_six_numbers, default=None, metavar="X,Y,Z,RX,RY,RZ",
                    help="the TCP pose the arm starts at, m and rad in the base frame (found by "
                         "IK from the default start joints; default: those joints)")
    ur.add_argument("--control", action="store_true",
                    help="read fault/state commands from stdin, answer JSON lines on stdout")
    ur.add_argument("--log-level", default="WARNING",
                    choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="stderr log level")
    return parser


def _six_numbers(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected six comma-separated numbers, got {text!r}") from None
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected six finite numbers, got {text!r}")
    return values


def _arm(tcp_offset: tuple[float, ...] | None, start_pose: tuple[float, ...] | None) -> Any:
    """The UR5e model with the given TCP, started at ``start_pose`` (ValueError if unreachable)."""
    from drivers.emulators.ur.arm_model import DEFAULT_START_Q_RAD, UR5eArmModel

    arm = UR5eArmModel(tcp_offset=tcp_offset or (0.0,) * 6)
    if start_pose is None:
        return arm
    q = arm.inverse_kinematics(start_pose, DEFAULT_START_Q_RAD)
    return UR5eArmModel(start_q_rad=q, tcp_offset=tcp_offset or (0.0,) * 6)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit status."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        host = require_loopback(args.host)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE

    from drivers.emulators.ur.emulator import UREmulator  # after the cheap checks

    try:
        arm = _arm(args.tcp_offset, args.start_pose)
    except ValueError as exc:
        print(f"error: --start-pose: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    emulator = UREmulator(host, arm=arm, unlock_delay_s=args.unlock_delay_s,
                          realtime=args.clock == "realtime")
    try:
        emulator.start()
    except OSError as exc:
        print(f"error: cannot serve the UR emulator on {host}: {exc.strerror or exc}",
              file=sys.stderr, flush=True)
        return EXIT_USAGE
    done = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        done.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    ports = emulator.ports
    print(f"ready {host} rtde={ports['rtde']} dashboard={ports['dashboard']} "
          f"script={ports['script']}", flush=True)
    if args.control:
        from drivers.emulators.ur.remote import serve_control

        threading.Thread(target=serve_control, args=(emulator, sys.stdin, sys.stdout, done),
                         name="ur-emu-control", daemon=True).start()
    try:
        while not done.wait(0.2):
            pass
    finally:
        emulator.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
