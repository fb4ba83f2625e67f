"""The composition root: the one place that puts the parts together for cli, app, trials and sweep.

It loads the configuration (every section a typed model its layer declares, checked at once
when it loads: nothing to register first, in this process or a trial worker), builds the node
registry, the tree loader, the robot and the runner. Nothing else calls
``engine.config.load_config``, ``builtin_registry``, ``TreeLoader`` or ``drivers.make_robot``
to assemble a run, so a change to any of them is made here.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from . import inputs
from .engine.config import Config, load_config, located
from .errors import InputError

__all__ = ["build_robot", "config_from_args", "load_config", "make_robot", "make_runner", "registry",
           "tree_loader"]


# -- configuration ---------------------------------------------------------------------------------
def config_from_args(args: argparse.Namespace, *, cell_object: bool = False) -> Config:
    """The configuration a command's options describe: ``--config``, ``--set``, and where the
    command takes them ``--seed`` and ``--fault`` (added to the config's ``faults``), and
    ``--object`` when ``cell_object`` (a run: it names the simulated cell's object,
    ``sim.object``; a trial series or a sweep selects its objects with it, passing each trial's
    its own way). Sets the input caps from it."""
    overrides: dict[str, Any] = {}
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    if cell_object and getattr(args, "object", None) is not None:
        overrides["sim.object"] = args.object
    cfg = load_config(args.config or None, args.sets, overrides, additions={"faults": _faults(args)})
    inputs.configure(cfg.settings.inputs)  # the caps of every file and count read from here on
    return cfg


def _faults(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The faults of ``--fault KIND@SECONDS`` (none where the command takes no --fault)."""
    texts = getattr(args, "fault", None) or []
    if not texts:
        return []
    from drivers.sim.faults import parse_fault_arg

    out = []
    for text in texts:
        try:
            out.append(parse_fault_arg(text))
        except ValueError as exc:
            raise InputError.at("--fault", f"--fault {text}: {exc}") from None
    return out


# -- nodes and trees -------------------------------------------------------------------------------
def registry() -> Any:
    """The node registry: the built-in kinds and the skills of every installed distribution."""
    from .engine.registry import builtin_registry

    return builtin_registry()


def tree_loader(config: dict[str, Any], *, settings: Any = None, command_line: bool = False) -> Any:
    """A TreeLoader over :func:`registry` and ``config``, checking tree values against the
    safety limits of ``settings`` (default: those :func:`load_config` made of ``config``).

    ``command_line``: a tree run or checked from the command line has nobody else to fill its
    blackboard, so a read of a key no earlier node writes is refused, and the warnings of keys
    written in some branches only are printed.
    """
    from .engine.config import settings_of
    from .engine.loader import TreeLoader

    settings = settings if settings is not None else settings_of(config)
    if not command_line:
        return TreeLoader(registry(), config, settings=settings)
    return TreeLoader(registry(), config, settings=settings, strict_dataflow=True,
                      on_warning=lambda w: print(w, file=sys.stderr))


# -- the robot and the runner ----------------------------------------------------------------------
def build_robot(settings: Any, now: Any) -> Any:
    """The device bundle of the configured backend (``drivers.make_robot``), not connected."""
    import drivers

    return drivers.make_robot(settings, now=now)


def make_robot(cfg: Config, now: Any) -> Any:
    """:func:`build_robot` of ``cfg``'s settings, with a bad config value (a backend that cannot
    load) reported where it was written."""
    try:
        return build_robot(cfg.settings, now)
    except ValueError as exc:  # ConfigFieldError and kin: a bad config value, located
        if getattr(exc, "key", None):
            raise located(cfg, exc) from None
        raise


def make_runner(tree: Any, cfg: Config, *, robot: Any, clock: Any, recorder: Any,
                max_seconds: float | None = None) -> Any:
    """The Runner of ``tree`` on a connected ``robot``, handed ``cfg``'s checked settings."""
    from .engine.runner import Runner

    return Runner(tree, config=cfg.data, settings=cfg.settings, robot=robot, clock=clock,
                  recorder=recorder, max_seconds=max_seconds)
