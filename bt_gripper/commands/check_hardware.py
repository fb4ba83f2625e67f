"""Connect to each device of the configured cell and print what it reports; moves only with --move.

For every device (arm, gripper, fingers, tactile): connect, print its identity (versions,
addresses), limits and current state, and for the tactile sensor one frame's statistics and
the measured frame rate. With ``--move`` each commanded device makes a small motion and comes
back, through the same safety layer a tree uses.

It says first which backend it checks: the real cell (``backend: real``, the addresses in the
config) or the simulated cell, which is a simulation and checks no hardware. Device details go
to stdout; each failure is printed once, to stderr, with what was tried and what to check.
Exit status as in README: 0 every device answered, 2 bad configuration, 3 a device failed or
the arm is in a safety stop (protective or emergency stop), 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bt_gripper.engine.config import Config
from bt_gripper.inputs import number_option
from drivers.base import (
    ConfigFieldError,
    DeviceError,
    Devices,
    EmergencyStopError,
    Pose,
    ProtectiveStopError,
    SafetyState,
)
from drivers.factory import load_backend
from drivers.safety import SafetyLimits, guard_devices

EXIT_OK, EXIT_BAD_INPUT, EXIT_DEVICE, EXIT_INTERRUPTED = 0, 2, 3, 130
OPTION_GROUPS = ("config",)
EXIT_CODES = {
    EXIT_OK: "every device answered",
    EXIT_BAD_INPUT: "a bad configuration or option",
    EXIT_DEVICE: "a device failed or the arm is in a safety stop (protective or emergency stop)",
}
DEVICES = ("arm", "gripper", "fingers", "tactile")
_MOVE_TIMEOUT_S = 10.0
MAX_SAMPLE_S = 60.0  # a frame rate is measured in a second; a minute is plenty


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --move, --only and --sample-s."""
    parser.add_argument(
        "--move",
        action="store_true",
        help="also move each device a little and back (gripper 5 mm, fingers "
        "2 mm and 5 deg, arm 5 mm up): nothing moves without it",
    )
    parser.add_argument(
        "--only",
        action="append",
        choices=DEVICES,
        metavar="DEVICE",
        help=f"check only this device (repeatable; one of {', '.join(DEVICES)})",
    )
    parser.add_argument(
        "--sample-s",
        type=number_option(gt=0, le=MAX_SAMPLE_S),
        default=1.0,
        metavar="S",
        help="how long to watch the tactile stream for its frame rate, s (default 1.0, at most "
        f"{MAX_SAMPLE_S:g})",
    )


class _Pacer:
    """Time for the check: the wall clock on hardware; on a simulated backend a virtual clock
    that advances only by stepping the simulated world."""

    def __init__(self) -> None:
        self.step: Callable[[float], None] | None = None
        self._t_s = 0.0

    def now(self) -> float:
        return self._t_s if self.step is not None else time.monotonic()

    def wait(self, dt_s: float) -> None:
        if self.step is None:
            time.sleep(dt_s)
            return
        self.step(dt_s)
        self._t_s += dt_s


def _what(backend: str) -> str:
    if backend == "sim":
        return "the simulated cell (backend: sim): a simulation, no hardware is contacted"
    if backend == "real":
        return "the real cell (backend: real)"
    if backend == "emulated":
        return ("the emulated cell (backend: emulated): the real drivers against emulators on "
                "loopback, no hardware is contacted")
    return f"backend {backend!r}"


def _hint(name: str, raw: Any, exc: BaseException) -> str:
    """What was tried and what to check, for a device that did not answer at connect."""
    cfg = getattr(raw, "config", None)
    if name == "arm" and hasattr(cfg, "host"):
        return (f"no RTDE answer from {cfg.host}:30004 ({exc}): is the controller on, in remote "
                f"control, reachable from this host?")
    if name == "gripper" and hasattr(cfg, "host"):
        return (f"no answer from the WSG at {cfg.host}:{cfg.port} ({exc}): is it powered, is "
                f"the address right (real.gripper.host/port), reachable from this host, and "
                f"no other client connected?")
    if name == "fingers" and hasattr(cfg, "port"):
        return (f"cannot talk to the Maestro on {cfg.port} ({exc}): is it plugged in, is the "
                f"port right (real.fingers.port; ls /dev/serial/by-id), is it in USB Dual Port "
                f"mode, and may this user open it (dialout group)?")
    if name == "tactile" and hasattr(cfg, "source"):
        return (f"no frames from camera source {cfg.source!r} ({exc}): is the GelSight Mini "
                f"plugged in, is real.tactile.source right (ls /dev/v4l/by-id), and is no "
                f"other program using it?")
    return str(exc)


def run(args: argparse.Namespace, cfg: Config) -> int:
    """Checks the devices; returns 0 (all answered), 2 (bad config), 3 (a device failed or
    the arm is in a safety stop) or 130 (interrupted)."""
    pacer = _Pacer()
    settings = cfg.settings  # checked when the configuration loaded
    backend_name = settings.backend
    limits = settings.limits
    try:
        backend = load_backend(backend_name)
        devices: Devices = backend.build_devices(settings, now=pacer.now)
    except (ConfigFieldError, ValueError) as exc:
        print(f"check-hardware: bad configuration: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except DeviceError as exc:  # the emulated cell's emulators could not start
        print(f"check-hardware: FAILED before any device was checked: {exc}", file=sys.stderr)
        return EXIT_DEVICE
    pacer.step = devices.step
    print(f"check-hardware: checking {_what(backend_name)}")
    try:
        return _check_all(args, devices, limits, pacer, backend_name)
    except KeyboardInterrupt:
        print("check-hardware: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _check_all(args: argparse.Namespace, devices: Devices, limits: SafetyLimits, pacer: _Pacer,
               backend_name: str) -> int:
    events: list[dict[str, Any]] = []
    arm, gripper, fingers = guard_devices(
        devices.arm, devices.gripper, devices.fingers, limits, events.append
    )
    checks: dict[str, tuple[Any, Any, Callable[..., None]]] = {
        "arm": (devices.arm, arm, _check_arm),
        "gripper": (devices.gripper, gripper, _check_gripper),
        "fingers": (devices.fingers, fingers, _check_fingers),
        "tactile": (devices.tactile, devices.tactile, _check_tactile),
    }
    selected = args.only or list(DEVICES)
    failed: list[str] = []
    connected: list[Any] = []
    try:
        for name in selected:
            raw, safe, check = checks[name]
            print(f"{name}:")
            try:
                try:
                    raw.connect()
                except (DeviceError, OSError) as exc:
                    raise _UnreachableError(_hint(name, raw, exc)) from exc
                connected.append(raw)
                describe = getattr(raw, "describe", None)
                if describe is not None:
                    for key, value in describe().items():
                        print(f"  {key}: {_fmt(value)}")
                check(raw, safe, args, pacer)
                print("  OK")
            except (DeviceError, OSError, _UnreachableError) as exc:
                # Once, on stderr: the stdout listing stops at the device that failed.
                print(f"check-hardware: {name} failed: {exc}", file=sys.stderr)
                failed.append(name)
    finally:
        for raw in reversed(connected):
            try:
                raw.close()
            except (DeviceError, OSError) as exc:
                print(f"check-hardware: closing {raw.name} failed: {exc}", file=sys.stderr)
    for event in events:
        if event.get("kind") == "refused":
            print(f"check-hardware: refused by the safety layer: {event}", file=sys.stderr)
    where = "the simulated cell: a simulation, no hardware checked" if backend_name == "sim" else (
        "the real cell" if backend_name == "real" else f"backend {backend_name!r}")
    if failed:
        print(f"check-hardware: FAILED: {', '.join(failed)} ({where})", file=sys.stderr)
        return EXIT_DEVICE
    print(f"check-hardware: all devices answered ({where})")
    return EXIT_OK


class _UnreachableError(Exception):
    """A device did not answer at connect; the message says what was tried and what to check."""


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)) and all(isinstance(v, float) for v in value):
        return "[" + ", ".join(f"{v:.4g}" for v in value) + "]"
    return str(value)


def _wait_still(is_moving: Callable[[], bool], what: str, pacer: _Pacer) -> None:
    deadline_s = pacer.now() + _MOVE_TIMEOUT_S
    pacer.wait(0.1)  # let the motion start before polling for its end
    while is_moving():
        if pacer.now() > deadline_s:
            raise DeviceError(what, f"still moving after {_MOVE_TIMEOUT_S} s")
        pacer.wait(0.05)


def _check_arm(raw: Any, arm: Any, args: argparse.Namespace, pacer: _Pacer) -> None:
    pose = arm.tcp_pose()
    state = arm.safety_state()
    if not hasattr(raw, "describe"):  # the real driver's description already has both
        print(f"  tcp_pose: {_fmt(pose.as_list())}")
        print(f"  safety_state: {state.value}")
    if state is not SafetyState.NORMAL:
        detail = getattr(raw, "stop_detail", lambda: "")()
        cls = ProtectiveStopError if state is SafetyState.PROTECTIVE_STOP else EmergencyStopError
        raise cls("arm", f"the arm is in a safety stop ({state.value}"
                         f"{': ' + detail if detail else ''}); release it on the teach pendant")
    if not args.move:
        return
    up = Pose(pose.x_mm, pose.y_mm, pose.z_mm + 5.0, pose.rx_deg, pose.ry_deg, pose.rz_deg)
    print("  moving 5 mm up and back at 10 mm/s")
    for target in (up, pose):
        arm.move_linear(target, 10.0, 100.0)
        _wait_still(arm.is_moving, "arm", pacer)
    print(f"  tcp_pose after: {_fmt(arm.tcp_pose().as_list())}")


def _check_gripper(raw: Any, gripper: Any, args: argparse.Namespace, pacer: _Pacer) -> None:
    limits = gripper.limits()
    print(
        f"  device limits: width [{limits.min_width_mm:g}, {limits.max_width_mm:g}] mm, "
        f"speed <= {limits.max_speed_mm_s:g} mm/s, force <= {limits.max_force_n:g} N"
    )
    state = gripper.state()
    print(
        f"  state: width {state.width_mm:.2f} mm, speed {state.speed_mm_s:.2f} mm/s, "
        f"force {state.force_n:.2f} N, {state.grasp_state.name}"
    )
    if not args.move:
        return
    width = state.width_mm
    target = width - 5.0 if width - 5.0 >= limits.min_width_mm else width + 5.0
    print(f"  moving to {target:.1f} mm and back at 20 mm/s")
    for goal in (target, width):
        gripper.move(goal, 20.0)

        def moving(goal: float = goal) -> bool:
            if hasattr(raw, "is_moving"):
                return bool(raw.is_moving())
            reading = gripper.state()
            return abs(reading.width_mm - goal) > 0.5 or abs(reading.speed_mm_s) > 0.1

        _wait_still(moving, "gripper", pacer)
    print(f"  width after: {gripper.state().width_mm:.2f} mm")


def _check_fingers(raw: Any, fingers: Any, args: argparse.Namespace, pacer: _Pacer) -> None:
    state = fingers.state()
    for side in ("left", "right"):
        reading = getattr(state, side)
        kind = "measured" if reading.measured else "estimated"
        print(
            f"  {side}: extension {reading.extension_mm:.2f} mm, angle {reading.angle_deg:.2f} deg ({kind})"
        )
    if not args.move:
        return
    left, right = state.left, state.right
    offset_mm = 2.0 if max(left.extension_mm, right.extension_mm) + 2.0 <= 30.0 else -2.0
    offset_deg = 5.0 if max(left.angle_deg, right.angle_deg) + 5.0 <= 45.0 else -5.0
    print(f"  moving both fingers {offset_mm:+g} mm and {offset_deg:+g} deg and back")
    fingers.set_targets(
        left_mm=left.extension_mm + offset_mm,
        right_mm=right.extension_mm + offset_mm,
        left_deg=left.angle_deg + offset_deg,
        right_deg=right.angle_deg + offset_deg,
    )
    _wait_still(fingers.is_moving, "fingers", pacer)
    fingers.set_targets(
        left_mm=left.extension_mm,
        right_mm=right.extension_mm,
        left_deg=left.angle_deg,
        right_deg=right.angle_deg,
    )
    _wait_still(fingers.is_moving, "fingers", pacer)


def _check_tactile(raw: Any, tactile: Any, args: argparse.Namespace, pacer: _Pacer) -> None:
    frame = tactile.latest()
    image = np.asarray(frame.image)
    means = image.reshape(-1, image.shape[-1]).mean(axis=0) if image.ndim == 3 else [image.mean()]
    print(
        f"  frame #{frame.frame_number}: shape {image.shape}, dtype {image.dtype}, "
        f"min {int(image.min())}, max {int(image.max())}, mean BGR "
        f"{', '.join(f'{m:.1f}' for m in means)}, std {image.std():.2f}"
    )
    print(
        f"  nominal: {tactile.resolution[0]}x{tactile.resolution[1]} px, "
        f"{tactile.mm_per_px:g} mm/px, {tactile.fps:g} fps"
    )
    first = frame.frame_number
    start_s = pacer.now()
    sample_s = max(0.05, args.sample_s)
    while pacer.now() - start_s < sample_s:
        pacer.wait(min(0.05, sample_s))
    last = tactile.latest().frame_number
    elapsed_s = pacer.now() - start_s
    print(f"  measured: {(last - first) / elapsed_s:.1f} frames/s over {elapsed_s:.2f} s")
