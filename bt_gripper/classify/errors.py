"""The located error of the classifier's files and options (models, data folders, simulated data).

A :class:`LocatedError` is a ``ValueError`` (skills catch it as one) that also knows its place:
a file (with a line and column when it has one), a folder or a command-line option. A command
turns it into the :class:`~bt_gripper.errors.InputError` it prints (``PLACE: error: MESSAGE``,
exit status 2) with :meth:`LocatedError.input_error`.
"""

from __future__ import annotations

from bt_gripper.errors import Diagnostic, InputError


class LocatedError(ValueError):
    """Bad input at a place: ``LocatedError(place, message)``; ``LocatedError(text)`` when the
    text names its place itself (then the command's name stands for the place)."""

    def __init__(self, place: str, message: str | None = None, line: int = 0, col: int = 0) -> None:
        from bt_gripper.inputs import printable

        if message is None:
            self.diagnostic: Diagnostic | None = None
            super().__init__(place)
            return
        self.diagnostic = Diagnostic(printable(place, 1000), line, col, message)
        where = f"{self.diagnostic.file}:{line}:{col}" if line > 0 else self.diagnostic.file
        super().__init__(f"{where}: {message}")

    @classmethod
    def from_input(cls, exc: InputError) -> LocatedError:
        """The first diagnostic of an :class:`InputError` (from :mod:`bt_gripper.inputs`) as this
        kind of error."""
        first = exc.diagnostics[0]
        return cls(first.file, first.message, first.line, first.col)

    def input_error(self, command: str) -> InputError:
        """What the command prints: at this error's place, or at ``command`` if it has none."""
        if self.diagnostic is None:
            return InputError.at(command, str(self))
        return InputError([self.diagnostic])
