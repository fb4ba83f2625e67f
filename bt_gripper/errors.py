"""One error taxonomy for bt-gripper (depends only on the leaf module :mod:`bt_gripper.fields`).

- :class:`InputError`: bad input from a person (tree file, config, arguments); exit status 2.
- :class:`ConfigFieldError`: a bad configuration value, located by its dotted key path.
- :class:`DeviceError`: a device fault (from :mod:`bt_gripper.fields`); exit status 3.
"""

from __future__ import annotations

from dataclasses import dataclass

from .fields import ConfigFieldError, DeviceError

__all__ = ["BtGripperError", "ConfigFieldError", "DeviceError", "Diagnostic", "InputError"]


class BtGripperError(Exception):
    """Base class of every error raised by bt-gripper itself."""


@dataclass(frozen=True)
class Diagnostic:
    """One located error in an input file, printed compiler style."""

    file: str
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}: error: {self.message}"


class InputError(BtGripperError):
    """Bad input: one or more located diagnostics (all errors of a file in one pass)."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        self.diagnostics = list(diagnostics)
        super().__init__("\n".join(str(d) for d in self.diagnostics))
