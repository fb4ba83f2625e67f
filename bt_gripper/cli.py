"""The command line: ``python main.py --tree TREE`` and the commands of TREE_FORMAT.md section 6.

This module parses the arguments and dispatches, nothing else. A run of a tree (``main.py
--tree TREE``, also ``main.py run --tree TREE``) goes to :func:`bt_gripper.app.run_tree`; every
other command is a module of ``bt_gripper/commands/`` with ``OPTION_GROUPS`` (the shared option
groups it takes, :mod:`bt_gripper.options`), ``EXIT_CODES``, ``configure_parser(parser)`` and
``run(args, cfg) -> int`` (``cfg`` the checked :class:`~bt_gripper.engine.config.Config`:
``cfg.settings`` typed, ``cfg.data`` the plain mapping), imported only when used so that
``validate`` starts fast. The configuration comes from the composition root
(:mod:`bt_gripper.compose`).

Exit status: 0 success; 1 the tree failed; 2 bad input (tree, config, arguments); 3 a device
fault or safety stop; 130 interrupted by SIGINT; 143 terminated by SIGTERM.
"""

from __future__ import annotations

import importlib
import logging
import os
import pkgutil
import sys
from types import ModuleType

from . import commands as _commands_pkg
from . import compose
from .engine.runner import EXIT_DEVICE, EXIT_FAILURE, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_SUCCESS
from .errors import InputError
from .options import EXIT_MEANINGS, Parser, exit_epilog, first_paragraph, parents

RUN = "run"
RUN_GROUPS = ("config", "sim", "run")
RUN_DESCRIPTION = "Run a behaviour tree on the configured backend (the simulated cell by default)."


def command_modules() -> dict[str, str]:
    """Command name -> module name of ``bt_gripper/commands/*`` (without importing them)."""
    return {
        info.name.replace("_", "-"): info.name
        for info in pkgutil.iter_modules(_commands_pkg.__path__)
        if not info.name.startswith("_")
    }


def build_parser(command: str) -> tuple[Parser, ModuleType | None]:
    """The parser of ``command`` and its module (None for a run of a tree)."""
    if command == RUN:
        parser = Parser(prog="main.py", description=RUN_DESCRIPTION, parents=parents(RUN_GROUPS))
        parser.add_argument("--tree", required=True, help="the tree file: a name in trees/ or a path")
        listing = ", ".join(sorted(command_modules()))
        parser.epilog = f"Commands: {listing} (main.py COMMAND --help).\n\n{exit_epilog(EXIT_MEANINGS)}"
        return parser, None
    module = importlib.import_module(f"{_commands_pkg.__name__}.{command_modules()[command]}")
    parser = Parser(prog=f"main.py {command}", description=first_paragraph(module.__doc__),
                    parents=parents(module.OPTION_GROUPS))
    module.configure_parser(parser)
    parser.epilog = "\n\n".join(text for text in (parser.epilog, exit_epilog(module.EXIT_CODES)) if text)
    return parser, module


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``main.py``, ``python -m bt_gripper`` and ``bt-gripper``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    named = bool(argv) and (argv[0] == RUN or argv[0] in command_modules())
    command = argv[0] if named else RUN
    parser, module = build_parser(command)
    args = parser.parse_args(argv[1:] if named else argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        cfg = compose.config_from_args(args, cell_object=module is None)
        if module is not None:
            return int(module.run(args, cfg))
        from .app import run_tree

        return run_tree(args, cfg)
    except InputError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return _reader_went_away()


def _reader_went_away() -> int:
    """``main.py skills | head``: the reader closed the pipe; stop quietly, as other tools do."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's final flush must not fail again
    except (OSError, ValueError):
        pass
    return EXIT_SUCCESS


__all__ = ["EXIT_DEVICE", "EXIT_FAILURE", "Parser", "main"]
