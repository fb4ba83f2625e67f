"""All four fake peers at once, and a ``real:`` config section that points at them.

``with FakeCell(tmp_dir) as cell: config = cell.config(base)`` starts the WSG server on
127.0.0.1, the Maestro on a pty, the ur_rtde stand-in's controller under 127.0.0.1 and writes
a short recording for the camera; ``config`` is ``base`` (e.g. configs/hardware.yaml) with
``backend: real`` and every address replaced by a fake's. Used by tests and dry runs of the
real backend; nothing in it can reach the cell's network.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

from drivers.fakes.maestro_pty import FakeMaestro
from drivers.fakes.recorded_camera import synthetic_frames, write_video
from drivers.fakes.ur_rtde_standin import FakeURController
from drivers.fakes.wsg_server import FakeWsgServer

LOOPBACK = "127.0.0.1"


class FakeCell:
    """Starts and stops the fake WSG, Maestro, UR controller and camera recording."""

    def __init__(self, workdir: str | Path, *, realtime: bool = True, frames: int = 50,
                 tcp_pose: tuple[float, ...] = (-0.3, -0.4, 0.3, 3.141592653589793, 0.0, 0.0),
                 wsg_kwargs: Mapping[str, Any] | None = None) -> None:
        self.workdir = Path(workdir)
        self.wsg = FakeWsgServer(realtime=realtime, **dict(wsg_kwargs or {}))
        # The fingers hold the pulses of a previous session (retracted, centred), so the
        # driver's estimates start from known positions.
        self.maestro = FakeMaestro(realtime=realtime,
                                   targets_us={0: 1000.0, 1: 1000.0, 2: 1500.0, 3: 1500.0})
        self.ur = FakeURController(tcp_pose=tcp_pose, realtime=realtime)
        self.frames = frames
        self.recording: Path | None = None

    def start(self) -> FakeCell:
        """Starts every fake."""
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.recording = write_video(self.workdir / "gelsight.avi",
                                     synthetic_frames(self.frames, size_px=(410, 308)))
        self.wsg.start()
        self.maestro.start()
        self.ur.serve(LOOPBACK)
        return self

    def stop(self) -> None:
        """Stops every fake."""
        self.ur.shutdown()
        self.maestro.stop()
        self.wsg.stop()

    def __enter__(self) -> FakeCell:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def real_section(self, base: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """``base`` (a ``real:`` section) with addresses, port, source replaced by the fakes'."""
        real = copy.deepcopy(dict(base or {}))
        arm = dict(real.get("arm") or {})
        arm.update(host=LOOPBACK, rtde="standin")
        gripper = dict(real.get("gripper") or {})
        gripper.update(host=LOOPBACK, port=self.wsg.port)
        fingers = dict(real.get("fingers") or {})
        # The fake answers from a thread of this process: on a loaded machine (a test run next
        # to others) it can take longer than the real board's 0.2 s deadline.
        fingers.update(port=self.maestro.port,
                       io_timeout_s=max(float(fingers.get("io_timeout_s") or 0.0), 1.0))
        tactile = dict(real.get("tactile") or {})
        tactile.update(source=str(self.recording), loop=True, discard_frames=2)
        real.update(arm=arm, gripper=gripper, fingers=fingers, tactile=tactile)
        return real

    def config(self, base: Mapping[str, Any]) -> dict[str, Any]:
        """A whole config: ``base`` with ``backend: real`` and ``real:`` pointing at the fakes."""
        config = copy.deepcopy(dict(base))
        config["backend"] = "real"
        config["real"] = self.real_section(config.get("real"))
        return config
