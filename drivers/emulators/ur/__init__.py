"""A wire-level UR5e controller emulator (RTDE, dashboard, script port) for ur_rtde.

- :mod:`.emulator`: :class:`UREmulator`, the servers on one loopback host plus a clock.
- :mod:`.controller`: :class:`URController`, state and logic stepped by explicit time.
- :mod:`.control_script`: the register protocol of ur_rtde's uploaded control script.
- :mod:`.arm_model`: the :class:`ArmModel` interface and the stand-alone :class:`UR5eArmModel`.
- :mod:`.kinematics`: UR5e forward kinematics, Jacobian and numerical IK (m, rad).
- :mod:`.rtde_codec`, :mod:`.rtde_fields`, :mod:`.dashboard`, :mod:`.codes`: protocol tables.
"""

from drivers.emulators.ur.arm_model import ArmModel, ArmState, UR5eArmModel
from drivers.emulators.ur.controller import URController
from drivers.emulators.ur.emulator import UREmulator

__all__ = ["ArmModel", "ArmState", "UR5eArmModel", "URController", "UREmulator"]
