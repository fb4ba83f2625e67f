"""The composition root: the one place that puts the parts together for cli, app, trials and sweep.

It loads the configuration (the checks of the sections other layers own registered first, once
per process: a spawned trial worker gets them the same way), builds the node registry, the tree
loader, the robot and the runner. Nothing else calls ``engine.config.load_config``,
``builtin_registry``, ``TreeLoader`` or ``drivers.make_robot`` to assemble a run, so a change
to any of them is made here.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from . import inputs
from .engine.config import Config, located, register_section_check
from .engine.config import load_config as _load_config
from .errors import InputError

_CHECKS_REGISTERED: list[bool] = []


# -- configuration ---------------------------------------------------------------------------------
def register_config_checks() -> None:
    """Register, once, the checks of the config sections the other layers own."""
    if _CHECKS_REGISTERED:
        return
    _register_section_checks()
    register_section_check(_skill_settings)
    _CHECKS_REGISTERED.append(True)


def _register_section_checks() -> None:
    """Checks of the config sections other layers own (cheap; the only file read is a depth
    calibration), run by load_config."""
    from bt_gripper.control.mpc_config import MpcConfig
    from bt_gripper.control.rub import RubConfig
    from bt_gripper.perception.config import TactileConfig
    from drivers.real import check_config as check_real

    def parsed(data: dict[str, Any]) -> list[tuple[str, str]]:
        for parse in (MpcConfig.from_config, TactileConfig.from_config, RubConfig.from_config):
            parse(data)  # raises ConfigFieldError(key, message), reported located
        return calibration_problems(TactileConfig.from_config(data), data.get("backend", "sim"))

    register_section_check(parsed, ("mpc", "tactile", "rub"))
    register_section_check(check_real, ("real",))
    # Read when the robot is built (drivers) or a skill starts: owned, checked there.
    register_section_check(lambda data: [], ("limits", "poses", "sim", "objects", "media", "skills"))


def calibration_problems(tactile: Any, backend: Any) -> list[tuple[str, str]]:
    """``method: depth``'s calibration file, read now: a bad one fails before a device moves
    (a skill reads it again when it starts; the file is small). The shipped tables belong to
    one sensor each: the real Mini's (``default``) reads the simulated sensor's frames wrong
    (depth about 0.6 of the truth, contact centres 20-40 px off), and the other way round."""
    name = tactile.contact.calibration
    if tactile.contact.method != "depth" or not name:
        return []
    key = "tactile.contact.calibration"
    if backend == "sim" and name == "default":
        return [(key, "'default' is the real GelSight Mini's table; the simulated cell's sensor "
                      "shades slopes with its own lights: use calibration: sim")]
    if backend == "real" and name == "sim":
        return [(key, "'sim' is the simulated sensor's table; the real cell needs its sensor's "
                      "own (calibrate-tactile, docs/tactile.md) or 'default', the shipped Mini table")]
    from .tactile_files import check_calibration

    try:
        check_calibration(name, tactile.mm_per_px)
    except ValueError as exc:
        return [(key, str(exc))]
    return []


def _skill_settings(data: dict[str, Any]) -> list[tuple[str, str]]:
    """``skills.*`` of the config, checked against the settings the skills' manifests declare."""
    from .engine.registry import skill_settings_problems

    return skill_settings_problems(registry(), data)


def load_config(paths: Any = None, sets: Any = (), overrides: dict[str, Any] | None = None) -> Config:
    """The checked configuration of ``paths`` (default configs/default.yaml), ``--set`` values
    and option ``overrides``; raises InputError with every error."""
    register_config_checks()
    return _load_config(paths, sets, overrides)


def config_from_args(args: argparse.Namespace) -> Config:
    """The configuration a command's options describe: ``--config``, ``--set``, and where the
    command takes them ``--seed``, ``--object`` and ``--fault``. Sets the input caps from it."""
    overrides: dict[str, Any] = {}
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    if getattr(args, "object", None) is not None:
        overrides["sim.object"] = args.object
    cfg = load_config(args.config or None, args.sets, overrides)
    inputs.configure(cfg.data.get("inputs"))  # the caps of every file and count read from here on
    faults = getattr(args, "fault", None)
    if faults:
        from drivers.sim.faults import parse_fault_arg

        entries = list(cfg.data.get("faults") or [])
        for text in faults:
            try:
                entries.append(parse_fault_arg(text))
            except ValueError as exc:
                raise InputError.at("--fault", f"--fault {text}: {exc}") from None
        cfg.data["faults"] = entries
    return cfg


# -- nodes and trees -------------------------------------------------------------------------------
def registry() -> Any:
    """The node registry: the built-in kinds and the skills of every installed distribution."""
    from .engine.registry import builtin_registry

    return builtin_registry()


def tree_loader(config: dict[str, Any], *, command_line: bool = False) -> Any:
    """A TreeLoader over :func:`registry` and ``config``.

    ``command_line``: a tree run or checked from the command line has nobody else to fill its
    blackboard, so a read of a key no earlier node writes is refused, and the warnings of keys
    written in some branches only are printed.
    """
    from .engine.loader import TreeLoader

    if not command_line:
        return TreeLoader(registry(), config)
    return TreeLoader(
        registry(), config, strict_dataflow=True, on_warning=lambda w: print(w, file=sys.stderr)
    )


# -- the robot and the runner ----------------------------------------------------------------------
def build_robot(config: dict[str, Any], now: Any) -> Any:
    """The device bundle of the configured backend (``drivers.make_robot``), not connected."""
    import drivers

    return drivers.make_robot(config, now=now)


def make_robot(cfg: Config, now: Any) -> Any:
    """:func:`build_robot`, with a bad config value reported where it was written."""
    try:
        return build_robot(cfg.data, now)
    except ValueError as exc:  # ConfigFieldError and kin: a bad config value, located
        if getattr(exc, "key", None):
            raise located(cfg, exc) from None
        raise


def make_runner(tree: Any, cfg: Config, *, robot: Any, clock: Any, recorder: Any,
                max_seconds: float | None = None) -> Any:
    """The Runner of ``tree`` on a connected ``robot``."""
    from .engine.runner import Runner

    return Runner(tree, config=cfg.data, robot=robot, clock=clock, recorder=recorder, max_seconds=max_seconds)
