"""The config value error, the device error base and two message helpers: a leaf module that
imports nothing of ours, so that every layer (engine, skills, control, perception, drivers) may
raise and word errors the same way.

The config sections themselves are typed models (:mod:`bt_gripper.sections`); a value that only
a device or a file can refuse (a backend that cannot load, a pose outside the workspace found
late) is a :class:`ConfigFieldError` naming its dotted key, which the engine locates in the YAML.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class ConfigFieldError(ValueError):
    """A configuration value is missing or wrong.

    Args:
        key: dotted path from the config root, e.g. ``mpc.horizon``.
        message: what is wrong, with the value, e.g. ``expected an int >= 1, got 0``.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


class DeviceError(Exception):
    """A device could not do what it was asked; ``device`` names it (e.g. ``"gripper"``).

    A device fault ends a run (exit status 3): no tree branch may drive a device after it.
    """

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        self.message = message
        super().__init__(f"{device}: {message}")


def number_text(x: float) -> str:
    """A bound or limit as a message shows it: ``30``, ``0.5``, ``1000000``."""
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def describe_range(
    *, gt: float | None = None, ge: float | None = None, le: float | None = None, lt: float | None = None
) -> str:
    """The bounds in words: ``> 0``, ``<= 30``, ``in (0, 1000]``, or an empty string."""
    lo, lo_open = (ge, False) if ge is not None else (gt, True)
    hi, hi_open = (le, False) if le is not None else (lt, True)
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{number_text(lo)}, {number_text(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {number_text(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {number_text(hi)}"
    return ""


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string (also for a word
    of more than 100 characters: no name is that long, and difflib's cost grows with it)."""
    if len(word) > 100:
        return ""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""
