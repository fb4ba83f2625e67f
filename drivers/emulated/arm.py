"""The UR5e of the emulated cell: the UR controller emulator's child process, kept in step with
the world, and the real driver (through the real ur_rtde) that drives it.

The arm is the emulator's: ur_rtde's commands move the emulator's UR5e (its kinematics, joint
limits and speeds), and at every world step the world's arm model is set to the pose the
emulator reports, so the scene (the rice, the ball, the card) feels the arm that the real
driver moved. A collision the world finds, or a protective stop the world's fault injector
starts, becomes a protective stop of the emulated controller, which the driver then sees on
RTDE as on the real cell.

Time: the child runs ``--clock manual``; :meth:`ArmLink.step` advances its controller by the
world's step (``step DT``, relative, so the controller keeps its own time line). ur_rtde waits
for the controller inside some calls (the constructors, which upload and start the control
script, and every command, which waits for the script's ready/done handshake on the
registers), and the constructors hold the GIL while they wait, so nothing in this process
could step the controller then: around those calls the link tells the child to ``free_run``
(its controller runs on the wall clock) and to ``hold`` again afterwards. The controller is then ahead of the
world by those cycles (a few per command, about a second for the connect), which only shifts
its time stamps. After each step the link waits until the driver's RTDE receive interface
holds the sample of the new controller time, so every tick reads the arm as of that tick,
whatever the machine's load.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from drivers.base import SafetyState
from drivers.emulators.ur.remote import EmulatorProcess
from drivers.sim.world import SimWorld
from drivers.ur5e.config import UR5eConfig
from drivers.ur5e.conversions import pose_from_rtde
from drivers.ur5e.driver import UR5eArm

log = logging.getLogger(__name__)

# ur_rtde calls that wait for controller cycles (the driver's names for them); the getters read
# what the RTDE stream delivered and need none.
WAITING_CALLS = frozenset({"moveL", "moveJ", "stopL", "stopJ", "reconnect"})
MAX_STEP_S = 1.0  # the child's limit for one step
STAMP_WAIT_S = 1.0  # at most this long for the RTDE stream to deliver a step's sample
STAMP_EPS_S = 1e-6


class ArmLink:
    """The emulator child and the world's arm, advanced together."""

    def __init__(self, process: EmulatorProcess, world: SimWorld) -> None:
        self.process = process
        self.world = world
        self.controller_s = 0.0
        self._lock = threading.Lock()
        self._waiting = 0
        self._closed = False
        self._relayed: SafetyState = SafetyState.NORMAL

    # ------------------------------------------------------------------ the driver's calls

    @contextlib.contextmanager
    def free_running(self) -> Iterator[None]:
        """Lets the controller run on the wall clock while a ur_rtde call waits for it."""
        with self._lock:
            self._waiting += 1
            if self._waiting == 1:
                self._request("free_run")
        try:
            yield
        finally:
            with self._lock:
                self._waiting -= 1
                if self._waiting == 0:
                    self._request("hold")

    def _request(self, command: str) -> dict[str, Any] | None:
        if self._closed:
            return None
        try:
            reply = self.process.request(command)
        except RuntimeError as exc:
            log.warning("emulated arm: %s", exc)
            return None
        self.controller_s = float(reply.get("time_s", self.controller_s))
        return reply

    # ------------------------------------------------------------------ the world's step

    def step(self, dt_s: float) -> None:
        """Advances the controller by ``dt_s`` and puts the world's arm where it now is."""
        if dt_s <= 0:
            return
        with self._lock:
            reply = self._request(f"step {min(dt_s, MAX_STEP_S)!r}")
        if reply is not None:
            self._follow(reply)

    def _follow(self, reply: dict[str, Any]) -> None:
        arm = self.world.arm
        prev = arm.pose[0], arm.pose[1], arm.pose[2]
        pose = pose_from_rtde(reply["tcp_pose"])
        arm.pose = pose.as_list()
        arm.q_deg = [math.degrees(q) for q in reply["q_rad"]]
        hit = self.world.cell.collision(prev, (pose.x_mm, pose.y_mm, pose.z_mm))
        if hit is not None and arm.safety is SafetyState.NORMAL:
            arm.halt(SafetyState.PROTECTIVE_STOP, f"collision: {hit}")
            self.world.emit({"kind": "fault", "device": "arm", "fault": "protective_stop",
                             "detail": f"t={self.world.time_s:.3f} s: collision: {hit}"})

    def relay_safety(self) -> None:
        """A stop that the world latched (a collision, an injected fault) reaches the
        controller, once."""
        safety = self.world.arm.safety
        if safety is self._relayed:
            return
        self._relayed = safety
        if safety is SafetyState.PROTECTIVE_STOP:
            self.process.fault("protective_stop")
        elif safety is SafetyState.EMERGENCY_STOP:
            self.process.fault("emergency_stop")

    def close(self) -> None:
        """Ends the child."""
        with self._lock:
            self._closed = True
            self.process.close()


class EmulatedUR5eArm(UR5eArm):
    """The real UR5e driver, its ur_rtde calls marked for the link's pump (nothing else
    changes: the same ur_rtde classes, arguments and error handling)."""

    def __init__(self, config: UR5eConfig, *, now: Callable[[], float], link: ArmLink,
                 on_close: Callable[[], None] | None = None) -> None:
        super().__init__(config, now=now)
        self._link = link
        self._on_close = on_close
        self._connecting = False

    def _call(self, what: str, fn: Callable[[], Any]) -> Any:
        if what not in WAITING_CALLS:
            return super()._call(what, fn)
        with self._link.free_running():
            return super()._call(what, fn)

    def _construct(self, what: str, build: Callable[[], Any]) -> Any:
        with self._link.free_running():
            return super()._construct(what, build)

    def connect(self) -> None:
        self._connecting = True  # the close() that connect() begins with keeps the cell
        try:
            super().connect()
        finally:
            self._connecting = False

    def close(self) -> None:
        """Closes the driver, and the emulated cell with it (the arm is the last device the
        Robot closes, after a session or a failed connect), except in ``connect()``."""
        with self._link.free_running():
            super().close()
        if not self._connecting and self._on_close is not None:
            self._on_close()

    def wait_for_sample(self, controller_s: float, timeout_s: float = STAMP_WAIT_S) -> bool:
        """Waits until the receive interface holds the controller's sample of ``controller_s``
        (False if it does not arrive in time, or nothing is connected)."""
        receive = self._receive
        if receive is None:
            return False
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if float(receive.getTimestamp()) >= controller_s - STAMP_EPS_S:
                    return True
            except RuntimeError:
                return False
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.0002)
