"""Test doubles for the engine: scripted skills, a fake robot, and a registry holding them."""

from __future__ import annotations

from typing import Any

from py_trees import common

from bt_gripper.engine.registry import Registry
from bt_gripper.engine.skill import Skill
from bt_gripper.engine.spec import REQUIRED, Field, Manifest, Port
from bt_gripper.fields import DeviceError

Status = common.Status
CODES = {"R": Status.RUNNING, "S": Status.SUCCESS, "F": Status.FAILURE}


class Journal:
    """What the doubles did, in order: (event, node name, tree time)."""

    def __init__(self) -> None:
        self.entries: list[tuple[str, str]] = []

    def add(self, event: str, name: str) -> None:
        self.entries.append((event, name))

    def of(self, event: str) -> list[str]:
        return [n for e, n in self.entries if e == event]

    def clear(self) -> None:
        self.entries.clear()


JOURNAL = Journal()


class Scripted(Skill):
    """Returns the statuses of ``script`` ("RRS": RUNNING, RUNNING, SUCCESS), then ``then``."""

    MANIFEST = Manifest(
        "scripted",
        "scripted statuses for engine tests",
        params={
            "script": Field("string", "one letter per tick: R, S or F", default="S"),
            "then": Field("string", "status after the script", default="S", choices=("R", "S", "F")),
        },
    )

    def on_start(self) -> None:
        JOURNAL.add("start", self.name)
        self.step = 0

    def on_running(self) -> Status:
        script = self.params["script"]
        code = script[self.step] if self.step < len(script) else self.params["then"]
        self.step += 1
        JOURNAL.add("tick", self.name)
        status = CODES[code]
        if status is Status.FAILURE:
            return self.fail(f"scripted failure at step {self.step}")
        return status

    def on_halted(self) -> None:
        JOURNAL.add("halt", self.name)


class Mirror(Skill):
    """Returns the status named by the blackboard value of ``key`` ("R", "S" or "F") every tick."""

    MANIFEST = Manifest(
        "mirror",
        "status from the blackboard",
        params={"key": Field("string", "blackboard key holding R, S or F", default=REQUIRED)},
    )

    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        reads, writes = super().blackboard_keys()
        return reads | {self._raw_params["key"]}, writes  # a key named by a parameter

    def on_start(self) -> None:
        JOURNAL.add("start", self.name)

    def on_running(self) -> Status:
        JOURNAL.add("tick", self.name)
        status = CODES[self.bb.get(self.params["key"], "R")]
        return self.fail("mirrored failure") if status is Status.FAILURE else status

    def on_halted(self) -> None:
        JOURNAL.add("halt", self.name)


class Flaky(Skill):
    """Fails its first ``failures`` activations, then succeeds (state survives re-activation)."""

    MANIFEST = Manifest(
        "flaky",
        "fails N times, then succeeds",
        params={"failures": Field("integer", "activations that fail", default=1, minimum=0)},
    )

    activations = 0

    def on_start(self) -> None:
        self.activations += 1
        JOURNAL.add("start", self.name)

    def on_running(self) -> Status:
        if self.activations <= self.params["failures"]:
            return self.fail(f"flaky failure {self.activations}")
        return Status.SUCCESS


class Boom(Skill):
    """Raises in ``where`` (start, running or halt); RUNNING otherwise."""

    MANIFEST = Manifest(
        "boom",
        "raises on purpose",
        params={
            "where": Field("string", "when to raise", default="running", choices=("start", "running", "halt"))
        },
    )

    def on_start(self) -> None:
        JOURNAL.add("start", self.name)
        if self.params["where"] == "start":
            raise RuntimeError("boom at start")

    def on_running(self) -> Status:
        if self.params["where"] == "running":
            raise RuntimeError("boom while running")
        return Status.RUNNING

    def on_halted(self) -> None:
        JOURNAL.add("halt", self.name)
        if self.params["where"] == "halt":
            raise RuntimeError("boom while halting")


class Faulty(Skill):
    """Raises a device error on its second tick."""

    MANIFEST = Manifest("faulty", "raises a device error")

    def on_start(self) -> None:
        self.n = 0

    def on_running(self) -> Status:
        self.n += 1
        if self.n >= 2:
            raise DeviceError("gripper", "gripper link dropped")
        return Status.RUNNING


class Typed(Skill):
    """Parameters of every type for validation tests; writes its inputs through."""

    MANIFEST = Manifest(
        "typed",
        "every parameter type",
        params={
            "c_desired": Field("number", "target", unit="px", default=5500, exclusive_minimum=0),
            "cycles": Field("integer", "count", default=3, minimum=1, maximum=10),
            "hold": Field("boolean", "keep going", default=False),
            "axis": Field("string", "axis", default="x", choices=("x", "y")),
            "pose": Field("pose", "where", default="home"),
            "depth_mm": Field("number", "required depth", unit="mm", default=REQUIRED, minimum=0, maximum=30),
        },
        inputs={"reference": Port("tactile.reference", "reference frame")},
        outputs={
            "label": Port("classification.label", "label"),
            "depth": Port("typed.depth_mm", "the depth it used"),
        },
    )

    def on_running(self) -> Status:
        self.write("label", f"seen-{self.read('reference')}")
        self.write("depth", self.params["depth_mm"])
        return Status.SUCCESS


class Mover(Skill):
    """Starts a motion on the fake robot, succeeds after ``ticks`` ticks, stops it when halted."""

    MANIFEST = Manifest(
        "mover",
        "moves the fake arm",
        params={"ticks": Field("integer", "ticks to finish", default=3, minimum=1)},
    )

    def check_devices(self, robot: Any) -> None:
        if robot is None:
            raise RuntimeError("mover needs a robot")

    def on_start(self) -> None:
        self.robot.commands.append(("move", self.name))
        self.left = self.params["ticks"]

    def on_running(self) -> Status:
        self.left -= 1
        return Status.SUCCESS if self.left <= 0 else Status.RUNNING

    def on_halted(self) -> None:
        self.robot.commands.append(("stop", self.name))


class FakeRobot:
    """Records commands, steps and safe stops; can be told to fail its safe stop."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, str]] = []
        self.steps = 0
        self.safe_stops = 0
        self.listeners: list[Any] = []
        self.fail_safe_stop = False

    def connect(self) -> None:
        self.commands.append(("connect", "robot"))

    def close(self) -> None:
        self.commands.append(("close", "robot"))

    def step(self, dt_s: float) -> None:
        self.steps += 1

    def safe_stop(self) -> None:
        self.safe_stops += 1
        self.commands.append(("safe_stop", "robot"))
        if self.fail_safe_stop:
            raise RuntimeError("arm did not answer")

    def add_listener(self, fn: Any) -> None:
        self.listeners.append(fn)


def registry() -> Registry:
    reg = Registry()
    for cls in (Scripted, Mirror, Flaky, Boom, Faulty, Typed, Mover):
        reg.register(cls)
    return reg
