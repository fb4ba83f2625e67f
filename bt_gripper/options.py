"""The command line's shared parts: the parser class, the option groups, renamed options, help text.

Every command's parser is a :class:`Parser` built from the option groups it declares
(argparse ``parents=``): an option exists only on the commands it acts on, so a command given
one it would ignore refuses it like any unknown option (one line, exit status 2).

========  =====================================================================================
group     options
========  =====================================================================================
config    --config FILE, --set KEY=VALUE, -v/--verbose (every command)
sim       --seed N, --object NAME (the simulated cell of a run, a trial series, a sweep)
seed      --seed N alone (a command that simulates no object)
run       --monitor [PORT], --monitor-host ADDR, --record DIR, --no-record, --fault KIND@S,
          --realtime, --step, --max-seconds S (a run of one tree: main.py --tree TREE)
trial     --fault, --realtime, --max-seconds (each trial of a series)
limit     --max-seconds (each trial of a sweep)
monitor   --monitor [PORT], --monitor-host ADDR (a run, a replay)
========  =====================================================================================

A renamed option keeps its old name for one release (:func:`renamed`): it works and prints one
warning line, ``main.py show: warning: --output is deprecated; use --out``.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

from .engine.runner import (
    EXIT_DEVICE,
    EXIT_FAILURE,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_SUCCESS,
    EXIT_TERMINATED,
)

#: What each exit status means (``EXIT_CODES`` of a command says which apply to it, and how).
EXIT_MEANINGS = {
    EXIT_SUCCESS: "success",
    EXIT_FAILURE: "the tree failed",
    EXIT_INPUT: "bad input (a tree, the configuration, an option)",
    EXIT_DEVICE: "a device fault or safety stop",
    EXIT_INTERRUPTED: "interrupted by SIGINT (Ctrl-C)",
    EXIT_TERMINATED: "terminated by SIGTERM",
}
#: The statuses every command can end with: main.py turns both signals into them in every phase.
SIGNAL_CODES = {code: EXIT_MEANINGS[code] for code in (EXIT_INTERRUPTED, EXIT_TERMINATED)}


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, with the paragraphs of a description or epilog kept apart."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paragraphs = [" ".join(p.split()) for p in text.split("\n\n") if p.strip()]
        return "\n\n".join(textwrap.fill(p, width, initial_indent=indent, subsequent_indent=indent)
                           for p in paragraphs)


class Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (``main.py tactile: error: argument --x: ...``),
    exit status 2, and the hint to ``--help`` instead of the usage text."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> Any:  # argparse's hook; never returns
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def plain(text: str) -> str:
    """Help text from a docstring: reST markup (````x````, ``:mod:`x```) as the plain words."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text)
    return re.sub(r"``(.+?)``", r"\1", text, flags=re.S)


def first_paragraph(doc: str | None) -> str:
    """The first paragraph of a docstring, as one plain line."""
    return " ".join(plain((doc or "").strip().split("\n\n")[0]).split())


def exit_epilog(codes: Mapping[int, str]) -> str:
    """``Exit status: 0 ...; 2 ...; 130 ...; 143 ....`` from a command's ``EXIT_CODES``."""
    shown = {**codes, **SIGNAL_CODES}
    return "Exit status: " + "; ".join(f"{code} {shown[code]}" for code in sorted(shown)) + "."


# -- the shared options ---------------------------------------------------------------------------
def positive_seconds(text: str) -> float:
    """A finite duration > 0 (argparse turns the error into a usage error, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got '{text}'") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got '{text}'")
    return value


#: Every shared option once: its names and add_argument's arguments.
OPTIONS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "--config": (("--config",), dict(
        action="append", default=[], metavar="FILE",
        help="a config file layered over configs/default.yaml: it changes only the keys it names "
        "(repeatable, in order)")),
    "--set": (("--set",), dict(
        action="append", default=[], metavar="KEY=VALUE", dest="sets",
        help="override one config value, e.g. --set rate_hz=30 (repeatable)")),
    "--verbose": (("-v", "--verbose"), dict(action="count", default=0, help="more log output (repeatable)")),
    "--seed": (("--seed",), dict(
        type=int, metavar="N", help="the seed of the simulated cell (the config's seed)")),
    "--object": (("--object",), dict(metavar="NAME", help="the object of the simulated cell (sim.object)")),
    "--monitor": (("--monitor",), dict(
        nargs="?", type=int, const=8765, metavar="PORT",
        help="serve a live page on 127.0.0.1:PORT (default 8765; 0 for any free port)")),
    "--monitor-host": (("--monitor-host",), dict(
        metavar="ADDR", help="bind the monitor here instead of 127.0.0.1 (the printed URL carries the run's "
        "token, which the page's stream needs off loopback)")),
    "--record": (("--record",), dict(metavar="DIR", help="write the run record into DIR")),
    "--no-record": (("--no-record",), dict(action="store_true", help="write no run record")),
    "--fault": (("--fault",), dict(
        action="append", default=[], metavar="KIND@SECONDS",
        help="inject a fault in the simulated cell: KIND@SECONDS or KIND~PROBABILITY_PER_S (repeatable)")),
    "--realtime": (("--realtime",), dict(
        action="store_true", help="tick on the wall clock even in the simulated cell")),
    "--step": (("--step",), dict(
        action="store_true", help="tick interactively: Enter is one tick, c continues, q halts")),
    "--max-seconds": (("--max-seconds",), dict(
        type=positive_seconds, metavar="S", help="stop after S seconds of tree time (> 0)")),
}
#: name -> (title in --help, its options); each command's ``OPTION_GROUPS`` names some of them.
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "config": ("configuration options", ("--config", "--set", "--verbose")),
    "sim": ("simulated cell options", ("--seed", "--object")),
    "seed": ("simulated cell options", ("--seed",)),
    "run": ("run options", ("--monitor", "--monitor-host", "--record", "--no-record", "--fault", "--realtime",
                            "--step", "--max-seconds")),
    "trial": ("options of each trial", ("--fault", "--realtime", "--max-seconds")),
    "limit": ("options of each trial", ("--max-seconds",)),
    "monitor": ("monitor options", ("--monitor", "--monitor-host")),
}


def parents(names: Sequence[str]) -> list[argparse.ArgumentParser]:
    """One parent parser per option group (new ones each time: a command may change their help)."""
    out = []
    for name in names:
        title, options = GROUPS[name]
        parent = argparse.ArgumentParser(add_help=False)
        group = parent.add_argument_group(title)
        for option in options:
            flags, kwargs = OPTIONS[option]
            group.add_argument(*flags, **kwargs)
        out.append(parent)
    return out


def describe(
    parser: argparse.ArgumentParser, option: str, help_text: str, *, metavar: str | None = None
) -> None:
    """Give a shared option this command's own help (``--object`` of trials takes a list)."""
    for action in parser._actions:  # argparse has no public lookup of an action by name
        if option in action.option_strings:
            action.help = help_text
            action.metavar = metavar or action.metavar
            return
    raise KeyError(option)


# -- renamed options ------------------------------------------------------------------------------
class _Renamed(argparse.Action):
    """An option's old name: parsed as the new one (same type, choices, values), with a warning."""

    def __init__(self, option_strings: list[str], dest: str, target: argparse.Action) -> None:
        super().__init__(option_strings, dest, nargs=target.nargs, const=target.const, type=target.type,
                         choices=target.choices, metavar=target.metavar, default=argparse.SUPPRESS,
                         help=argparse.SUPPRESS)
        self.target = target

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        new = max(self.target.option_strings, key=len)
        print(f"{parser.prog}: warning: {option_string} is deprecated; use {new}", file=sys.stderr)
        self.target(parser, namespace, values, option_string)


def renamed(container: Any, target: argparse.Action, *old: str) -> argparse.Action:
    """Keep the ``old`` names of ``target`` (what ``add_argument`` returned) working for one
    release: each is hidden from --help and prints one deprecation line when used."""
    if target.required:  # argparse would not count the old name as the required option given
        raise ValueError(f"{target.option_strings[0]} is required: an old name cannot stand for it")
    return container.add_argument(*old, action=_Renamed, dest=target.dest, target=target)
