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
    """One located error, printed compiler style: ``FILE:LINE:COL: error: MESSAGE``.

    ``line`` 0 means the place is not a position in a text (a whole file, a command-line
    option such as ``--fault``): it prints as ``PLACE: error: MESSAGE``.
    """

    file: str
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        if self.line <= 0:
            return f"{self.file}: error: {self.message}"
        return f"{self.file}:{self.line}:{self.col}: error: {self.message}"

    @classmethod
    def at(cls, place: str, message: str) -> Diagnostic:
        """An error at a place that has no line (an option, a whole file, a folder)."""
        return cls(str(place), 0, 0, message)


class InputError(BtGripperError):
    """Bad input: one or more located diagnostics (all errors of a file in one pass)."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        self.diagnostics = list(diagnostics)
        super().__init__("\n".join(str(d) for d in self.diagnostics))

    @classmethod
    def at(cls, place: str, message: str) -> InputError:
        """One error at a place that has no line (see :meth:`Diagnostic.at`)."""
        return cls([Diagnostic.at(place, message)])
