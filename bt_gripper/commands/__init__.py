"""CLI commands: each module has configure_parser(parser) and run(args, cfg) -> int (cfg: the checked
configuration, engine.config.Config)."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

from bt_gripper.errors import InputError


def reporting_input_errors(run: Callable[..., int]) -> Callable[..., int]:
    """A command's ``run`` that prints an :class:`InputError` and returns 2, also when a test
    calls it directly (the CLI would do the same)."""

    @functools.wraps(run)
    def wrapper(*args: Any, **kwargs: Any) -> int:
        try:
            return run(*args, **kwargs)
        except InputError as exc:
            print(exc, file=sys.stderr)
            return 2

    return wrapper
