"""The dashboard server's command table (port 29999): one ASCII line in, one line out.

Reply texts are those ur_rtde 1.6.5 matches exactly (``Starting program``, ``Stopped``,
``Pausing program``, ``Protective stop releasing``, a four-part version, a numeric serial;
see /work/shared/reference/ur_rtde_wire.md 5) and UR's wording for the rest as far as known.
Replies end in ``\\n`` only: with ``\\r\\n`` every exact-match check in ur_rtde fails.
"""

from __future__ import annotations

from collections.abc import Callable

from drivers.emulators.ur.codes import (
    POLYSCOPE_VERSION,
    ROBOT_MODEL,
    SERIAL_NUMBER,
    RobotMode,
    RuntimeState,
    SafetyMode,
)
from drivers.emulators.ur.controller import URController

GREETING = "Connected: Universal Robots Dashboard Server"
MAX_LINE_BYTES = 4096
UNLOCK_TOO_EARLY = ("Cannot unlock protective stop until 5s after occurrence. Always inspect "
                    "cause of protective stop before unlocking")

_PROGRAM_STATES = {RuntimeState.STOPPING: "STOPPED", RuntimeState.STOPPED: "STOPPED",
                   RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSING: "PAUSED",
                   RuntimeState.PAUSED: "PAUSED", RuntimeState.RESUMING: "PLAYING"}


class Reply:
    """A reply line, and whether the server then closes the connection (``quit``)."""

    def __init__(self, text: str, close: bool = False) -> None:
        self.text = text
        self.close = close


def _play(c: URController, _arg: str) -> str:
    return "Starting program" if c.play() else "Failed to execute: play"


def _pause(c: URController, _arg: str) -> str:
    return "Pausing program" if c.pause() else "Failed to execute: pause"


def _stop(c: URController, _arg: str) -> str:
    # ur_rtde sends "stop" after its own stopScript, when the program has already ended,
    # and requires "Stopped" then too.
    c.stop_program()
    return "Stopped"


def _unlock(c: URController, _arg: str) -> str:
    return "Protective stop releasing" if c.unlock_protective_stop() else UNLOCK_TOO_EARLY


def _running(c: URController, _arg: str) -> str:
    return f"Program running: {str(c.runtime_state == RuntimeState.PLAYING).lower()}"


def _program_state(c: URController, _arg: str) -> str:
    return f"{_PROGRAM_STATES[c.runtime_state]} {c.loaded_program or '<unnamed>'}"


def _load(c: URController, arg: str) -> str:
    # Only the name is kept: the emulator runs uploaded rtde_control scripts, not .urp files.
    c.loaded_program = arg
    return f"Loading program: {arg}"


def _loaded(c: URController, _arg: str) -> str:
    return f"Loaded program: {c.loaded_program}" if c.loaded_program else "No program loaded"


def _action(effect: Callable[[URController], None], text: str) -> Callable[[URController, str],
                                                                           str]:
    def run(c: URController, _arg: str) -> str:
        effect(c)
        return text
    return run


def _fixed(text: str) -> Callable[[URController, str], str]:
    return lambda _c, _arg: text


# Exact commands (case-insensitive) -> handler(controller, argument) -> reply.
COMMANDS: dict[str, Callable[[URController, str], str]] = {
    "play": _play,
    "pause": _pause,
    "stop": _stop,
    "unlock protective stop": _unlock,
    "close popup": _fixed("closing popup"),
    "close safety popup": _fixed("closing safety popup"),
    "polyscopeversion": _fixed(f"URSoftware {POLYSCOPE_VERSION} (Dec 01 2023)"),
    "version": _fixed(f"Version: {POLYSCOPE_VERSION}"),
    "get serial number": _fixed(SERIAL_NUMBER),
    "get robot model": _fixed(ROBOT_MODEL),
    "is in remote control": _fixed("true"),
    "get operational mode": _fixed("NONE"),
    "robotmode": lambda c, _a: f"Robotmode: {RobotMode(c.robot_mode).name}",
    "safetymode": lambda c, _a: f"Safetymode: {SafetyMode(c.safety_mode).name}",
    "safetystatus": lambda c, _a: f"Safetystatus: {SafetyMode(c.safety_mode).name}",
    "programstate": _program_state,
    "running": _running,
    "isprogramsaved": _fixed("true <unnamed>"),
    "get loaded program": _loaded,
    "power on": _action(URController.power_on, "Powering on"),
    "power off": _action(URController.power_off, "Powering off"),
    "brake release": _action(URController.brake_release, "Brake releasing"),
    "restart safety": _action(URController.restart_safety, "Restarting safety"),
    "shutdown": _fixed("Shutting down"),
    "clear operational mode": _fixed("No longer controlling the operational mode. "
                                     "Current operational mode: 'NONE'."),
}
# Commands that take an argument after the keyword.
PREFIX_COMMANDS: dict[str, Callable[[URController, str], str]] = {
    "load": _load,
    "popup": _fixed("showing popup"),
    "addtolog": _fixed("Added log message"),
    "set operational mode": lambda _c, arg: f"Operational mode '{arg}' is set",
}


def respond(line: str, controller: URController) -> Reply:
    """The reply to one command line (without its line end)."""
    command = line.strip()
    key = command.lower()
    if key == "quit":
        return Reply("Disconnected", close=True)
    handler = COMMANDS.get(key)
    if handler is not None:
        return Reply(handler(controller, ""))
    for prefix, prefixed in PREFIX_COMMANDS.items():
        if key.startswith(prefix + " "):
            return Reply(prefixed(controller, command[len(prefix) + 1:].strip()))
    return Reply(f"could not understand: '{command}'")
