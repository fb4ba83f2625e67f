"""The emulated backend (``backend: emulated``): the real drivers against emulators on loopback.

``build_devices(settings, *, now)`` builds the simulated world of the sim backend (the same
physics, scene, seed and injected faults), starts the emulated cell around it
(:mod:`drivers.emulated.cell`: the UR controller emulator in a child process for the real
ur_rtde, the WSG's binary protocol on TCP, the Maestro on a pty, the GelSight Mini as an MJPEG
stream for OpenCV) and builds the four real drivers of ``drivers.real`` from the ``real:``
section, pointed at the addresses the emulators took. The only difference from the real cell
is this switch and those addresses (configs/emulated.yaml against configs/hardware.yaml).

Time (one decision for all devices):

* The run's clock is the tree clock the runner hands the backend (a virtual clock, as for the
  sim backend, unless ``--realtime``); the world is stepped by ``Robot.step(dt)`` before every
  tick, so world time equals tree time at every tick, and the drivers stamp and judge their
  readings on that clock (``now``), as they do on the cell with the wall clock.
* The emulators follow the world, never the wall: the UR controller runs ``--clock manual`` and
  advances by each world step (plus the cycles ur_rtde's calls wait for; see
  :mod:`drivers.emulated.arm`), the WSG and Maestro peers are stepped with the world and report
  its gripper and fingers, the camera sends a frame when the world's sensor period begins.
* The world's arm follows the emulator (not the other way round): the commands reach the arm
  through ur_rtde, and only the emulator runs the UR5e's kinematics, limits and the control
  script, so the scene must feel that arm. The world still owns collisions and injected
  faults, which become the controller's protective stop.
* Each step waits until the drivers hold what it produced (the RTDE sample of the new controller
  time, the new camera frame; bounded waits), so a tick never reads the previous step's arm or
  frame because a socket was slower than the CPU.
* Each step is paced so that world time never runs ahead of the wall clock: the drivers'
  own rate limits and deadlines are wall time (the WSG's 20 Hz goals, ur_rtde's and the
  sockets' timeouts, the reconnect interval), and they must see the device rates of the cell.
  A run therefore takes at least its tree time, like the real cell; when a tick takes longer
  than its period, the world (and every emulator with it) falls behind the wall clock, never
  the drivers behind the world.
"""

from __future__ import annotations

import atexit
from collections.abc import Callable
from typing import Any

from drivers.base import Devices, EventListener


def build_devices(settings: Any, *, now: Callable[[], float]) -> Devices:
    """Starts the emulated cell and builds the real drivers against it (not yet connected)."""
    from drivers.emulated.arm import EmulatedUR5eArm
    from drivers.emulated.cell import EmulatedCell
    from drivers.frame_health import FrameHealthGuard
    from drivers.gelsight_camera.driver import GelSightMini
    from drivers.maestro.driver import MaestroFingers
    from drivers.sim.world import SimWorld
    from drivers.wsg.driver import WsgGripper

    world = SimWorld.from_config(settings)
    cell = EmulatedCell(world, settings.real).start()
    atexit.register(cell.close)
    real = cell.driver_settings()
    assert cell.link is not None
    arm = EmulatedUR5eArm(real.arm, now=now, link=cell.link, on_close=cell.close)
    gripper = WsgGripper(real.gripper, now=now)
    fingers = MaestroFingers(real.fingers, now=now, key="real.fingers")
    camera = GelSightMini(real.tactile, now=now)
    cell.arm_driver, cell.camera_driver = arm, camera
    drivers = (arm, gripper, fingers, camera)
    tactile = FrameHealthGuard(camera, camera.config.frame_health, now)

    def subscribe(listener: EventListener) -> None:
        for driver in drivers:
            driver.add_fault_listener(listener)
        world.subscribe(listener)

    return Devices(arm=arm, gripper=gripper, fingers=fingers, tactile=tactile, step=cell.step,
                   subscribe=subscribe, sim_world=world)
