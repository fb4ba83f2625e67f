"""The emulated cell: one simulated world behind four wire-level emulators on loopback and a pty.

:class:`EmulatedCell` starts, from the checked ``real:`` section and the simulated world:

* the UR controller emulator in a child process (:mod:`drivers.emulated.arm`), on the
  configured loopback host, or on a free 127.0.0.N when another run holds that one's ports
  (ur_rtde's ports are fixed, so parallel trials need one address each);
* the WSG peer (:mod:`drivers.emulated.wsg`) on the configured loopback host and port (any
  free port when that one is taken), its fingers the world's gripper;
* the Maestro peer (:class:`drivers.fakes.maestro_pty.FakeMaestro`) on a fresh pty; at every
  step the targets it was sent become the world's finger targets through the channel map and
  calibration of ``real.fingers``;
* the GelSight stream (:mod:`drivers.emulated.camera`) on the configured loopback host.

``driver_settings()`` is the ``real:`` section with the addresses the emulators actually
took: the drivers are built from it. :meth:`step` advances everything by one world step.
"""

from __future__ import annotations

import atexit
import logging
import os
import time
from typing import Any
from urllib.parse import urlsplit

from drivers.base import ConfigFieldError, DeviceError, Pose
from drivers.emulated.arm import ArmLink, EmulatedUR5eArm
from drivers.emulated.camera import MjpegStream
from drivers.emulated.wsg import WorldWsgServer
from drivers.emulators.loopback import free_loopback_host, ports_free, require_loopback
from drivers.emulators.ur.codes import DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT
from drivers.emulators.ur.remote import EmulatorProcess
from drivers.fakes.maestro_pty import FakeMaestro
from drivers.gelsight_camera.driver import GelSightMini
from drivers.real import RealSettings
from drivers.sim.tactile import SimGelSight
from drivers.sim.world import SimWorld
from drivers.ur5e.conversions import pose_to_rtde

log = logging.getLogger(__name__)

UR_PORTS = (RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT)
FRAME_WAIT_S = 2.0  # at most this long for the camera driver to receive a published frame
DEFAULT_CAMERA_PORT = 8554
ARM_START_ATTEMPTS = 5


class EmulatedCell:
    """The world and its emulators; ``start()`` brings them up, ``close()`` ends them."""

    def __init__(self, world: SimWorld, real: RealSettings) -> None:
        self.world = world
        self.real = real
        self.camera = SimGelSight(world, world.config.tactile, seed=world.seed)
        self.link: ArmLink | None = None
        self._arm_host = ""  # where the UR emulator serves (set when it started)
        self.wsg: WorldWsgServer | None = None
        self.maestro: FakeMaestro | None = None
        self.stream: MjpegStream | None = None
        self.arm_driver: EmulatedUR5eArm | None = None
        self.camera_driver: GelSightMini | None = None
        self._last_frame = -1
        self._wall_start_s: float | None = None
        self._closed = False
        self._relayed: set[str] = set()

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> EmulatedCell:
        """Starts the four emulators (ConfigFieldError for an address off loopback, before any
        starts; DeviceError naming the device that cannot start)."""
        _loopback("real.arm.host", self.real.arm.host)
        _loopback("real.gripper.host", self.real.gripper.host)
        _stream_address(self.real.tactile.source)
        try:
            self._start_arm()
            self._start_gripper()
            self._start_fingers()
            self._start_camera()
        except Exception:
            self.close()
            raise
        return self

    def _start_arm(self) -> None:
        cfg = self.real.arm
        host = _loopback("real.arm.host", cfg.host)
        sim_arm = self.world.config.arm
        tcp_offset = (0.0, 0.0, sim_arm.tool_length_mm / 1000.0, 0.0, 0.0, 0.0)
        start = pose_to_rtde(Pose(*sim_arm.start_pose.as_list()))
        problem = ""
        for _ in range(ARM_START_ATTEMPTS):
            if not ports_free(host, UR_PORTS):
                # Another run holds them (parallel trials): a free address of this process's own.
                host = free_loopback_host(UR_PORTS, worker=f"pid{os.getpid()}")
            process = EmulatorProcess(host, clock="manual", tcp_offset=tcp_offset,
                                      start_pose=start)
            try:
                process.start()
            except RuntimeError as exc:  # lost a race for the ports: try another address
                problem = str(exc)
                host = free_loopback_host(UR_PORTS, worker=f"pid{os.getpid()}")
                continue
            if host != cfg.host:
                log.info("emulated arm: %s is busy; the UR emulator serves on %s", cfg.host, host)
            self.link = ArmLink(process, self.world)
            self._arm_host = host
            return
        raise DeviceError("arm", f"the UR emulator did not start: {problem}")

    def _start_gripper(self) -> None:
        cfg = self.real.gripper
        host = _loopback("real.gripper.host", cfg.host)
        model = self.world.gripper
        try:
            server = WorldWsgServer(model, host=host, port=cfg.port, script_running=True,
                                    script_ids=(cfg.script_measure_id, cfg.script_position_id))
            server.start()
        except OSError:  # the configured port is taken or privileged: any free one
            server = WorldWsgServer(model, host=host, port=0, script_running=True,
                                    script_ids=(cfg.script_measure_id, cfg.script_position_id))
            server.start()
        self.wsg = server

    def _start_fingers(self) -> None:
        cfg = self.real.fingers
        self.maestro = FakeMaestro(channel_min_us=cfg.channel_min_us,
                                   channel_max_us=cfg.channel_max_us).start()

    def _start_camera(self) -> None:
        cfg = self.real.tactile
        host, port = _stream_address(cfg.source)
        self.stream = MjpegStream(host, port, fps=cfg.fps, crop_fraction=cfg.crop_fraction,
                                  extra_top_px=cfg.crop_extra_top_px).start()
        self.camera.connect()
        self._publish_frame()

    def driver_settings(self) -> RealSettings:
        """``real:`` with the addresses the emulators took."""
        assert self.wsg is not None and self.maestro is not None and self.stream is not None
        real = self.real
        return real.model_copy(update={
            "arm": real.arm.model_copy(update={"host": self._arm_host, "rtde": "ur_rtde"}),
            "gripper": real.gripper.model_copy(update={"host": self.wsg.address[0],
                                                       "port": self.wsg.port}),
            "fingers": real.fingers.model_copy(update={"port": self.maestro.port}),
            "tactile": real.tactile.model_copy(update={"source": self.stream.url}),
        })

    def close(self) -> None:
        """Ends every emulator (idempotent)."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)  # registered by the backend; a worker runs many cells
        stops = [part.stop for part in (self.maestro, self.wsg) if part is not None]
        for stop in ([self.stream.close] if self.stream is not None else []) + stops:
            try:
                stop()
            except Exception as exc:  # the others still have to end
                log.warning("emulated cell: stopping an emulator failed: %s", exc)
        if self.link is not None:
            self.link.close()

    # ------------------------------------------------------------------ stepping

    def step(self, dt_s: float) -> None:
        """One world step of ``dt_s``: the fingers take their new targets, the controller and
        the world advance, the peers report, a new camera frame goes out; paced so that world
        time never runs ahead of the wall clock (the drivers rate-limit on it)."""
        if self._closed:
            return
        self._pace(dt_s)
        self._fingers_follow()
        link = self.link
        assert link is not None and self.wsg is not None and self.maestro is not None
        link.step(dt_s)
        self.world.step(dt_s)
        link.relay_safety()
        self._relay_faults()
        self.wsg.step(dt_s)
        self.maestro.step(dt_s)
        if self.stream is not None:
            self.stream.stop_free_run()
        self._publish_frame(wait=True)
        if self.arm_driver is not None:
            self.arm_driver.wait_for_sample(link.controller_s)

    def _relay_faults(self) -> None:
        """An injected fault reaches the device's emulator, once: the drivers find it on the
        wire (the arm's through the controller; black and repeated frames are rendered so)."""
        faults = self.world.faults
        if not faults.specs:
            return
        wsg, maestro, stream = self.wsg, self.maestro, self.stream
        assert wsg is not None and maestro is not None and stream is not None
        relays = {"gripper_link_drop": lambda: (wsg.set_silent(True), wsg.drop_connection()),
                  "gripper_silent": lambda: wsg.set_silent(True),
                  "finger_serial_timeout": lambda: maestro.set_silent(True),
                  "camera_stall": lambda: stream.set_silent(True)}
        for kind, relay in relays.items():
            if kind not in self._relayed and faults.active(kind, self.world.time_s) is not None:
                self._relayed.add(kind)
                relay()

    def _pace(self, dt_s: float) -> None:
        now = time.monotonic()
        if self._wall_start_s is None:
            self._wall_start_s = now - self.world.time_s
        ahead_s = self.world.time_s + dt_s - (now - self._wall_start_s)
        if ahead_s > 0:
            time.sleep(ahead_s)

    def _fingers_follow(self) -> None:
        maestro, cfg = self.maestro, self.real.fingers
        assert maestro is not None
        targets: dict[str, float | None] = {}
        for side in ("left", "right"):
            channels = getattr(cfg, side)
            linear_us = maestro.target_us(channels.linear_channel)
            rotation_us = maestro.target_us(channels.rotation_channel)
            # A channel that was never sent a target (0 us: no pulses) keeps the world's target.
            targets[f"{side}_mm"] = (channels.linear_calibration.from_us(linear_us)
                                     if linear_us > 0 else None)
            targets[f"{side}_deg"] = (cfg.servo(side).from_us(rotation_us)
                                      if rotation_us > 0 else None)
        self.world.fingers.set_targets(**targets)

    def _publish_frame(self, *, wait: bool = False) -> None:
        stream = self.stream
        if stream is None:
            return
        try:
            frame = self.camera.latest()
        except DeviceError:  # a stalled camera (injected fault): nothing new to send
            return
        if frame.frame_number == self._last_frame:
            return
        self._last_frame = frame.frame_number
        driver = self.camera_driver
        before = driver.describe()["frames"] if driver is not None else 0
        stream.publish(frame.image)
        if wait and driver is not None and stream.clients > 0:
            deadline = time.monotonic() + FRAME_WAIT_S
            while driver.describe()["frames"] <= before and time.monotonic() < deadline:
                time.sleep(0.0005)


def _loopback(key: str, host: str) -> str:
    try:
        return require_loopback(host)
    except ValueError as exc:
        raise ConfigFieldError(key, str(exc)) from exc


def _stream_address(source: Any) -> tuple[str, int]:
    """The loopback host and port of the camera's ``http://`` source (the default port if the
    source names none)."""
    text = str(source)
    if not text.startswith("http://"):
        raise ConfigFieldError("real.tactile.source", f"the emulated camera is an MJPEG stream: "
                                                      f"expected http://127.0.0.N:PORT/..., got {text!r}")
    parts = urlsplit(text)
    return _loopback("real.tactile.source", parts.hostname or ""), parts.port or DEFAULT_CAMERA_PORT
