"""What a classifier command asks of the simulated cell: objects, seeds, trials, squeeze, jobs.

The command-line options (:func:`add_sim_arguments`), their parsing into a :class:`SimRequest`
(:func:`sim_request`) and the per-grasp draws that depend only on object and seed (residual
grains, the squeeze's area factor). How the frames are then made: :mod:`._sim_frames`; the
whole picture: :mod:`._classifier_data`.
"""

from __future__ import annotations

import argparse
import os
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_gripper import inputs
from bt_gripper.classify.errors import LocatedError
from bt_gripper.options import renamed

DEFAULT_TRAIN_SEEDS = "0:100"
DEFAULT_COUNT = 1
DEFAULT_GRAIN_SHARE = 0.5
GRAINS_WHEN_PRESENT = (1, 3)
"""Residual grains of a grasp that has them: drawn per seed from this range (inclusive)."""
AREAS = ("perception", "true")
DEFAULT_AREA_RANGE = "0.35:1.8"
DEFAULT_TREE = "singulation.yaml"
DEFAULT_TRAIN_TRIALS = 20
DEFAULT_TRAIN_TRIAL_SEED = 7001
"""Series seed of the shipped model's trial frames; evaluate in-trial with any other."""
TRIAL_MAX_SECONDS = 180.0
"""Tree time a data-collecting trial may take (a singulation reaches classify in ~25 s)."""
SOURCES = ("grasp", "trial")
MAX_COUNT = 100
"""Frames per grasp."""
MAX_TRIALS = 1000
"""Trials per object."""
MAX_JOBS = 64
MAX_SEED = 2**32
"""Seeds of the grasp frames lie below this (more than any data set needs: a larger one is a typo)."""


class SimDataError(LocatedError):
    """Bad request for simulated data: ``SimDataError(option, message)``."""


@dataclass(frozen=True)
class SimRequest:
    """Which simulated frames to render."""

    objects: tuple[str, ...]
    seeds: range
    count: int = DEFAULT_COUNT
    grain_share: float = DEFAULT_GRAIN_SHARE
    area: str = "perception"
    area_range: tuple[float, float] = (0.35, 1.8)
    trials: int = 0
    trial_seed: int = DEFAULT_TRAIN_TRIAL_SEED
    tree: str = DEFAULT_TREE
    jobs: int = 1

    def describe(self) -> str:
        grasps = (
            f"grasp frames of {len(self.objects)} objects x seeds {self.seeds.start}:{self.seeds.stop} "
            f"x {self.count}, grains in {self.grain_share:.0%} of the grasps, squeezed to "
            f"{_range_text(self.area_range)} x the setpoint of the {self.area} contact area"
            if len(self.seeds)
            else "no grasp frames"
        )
        trials = (
            f"; the classify frame of {self.trials} '{self.tree}' trials per object (series seed "
            f"{self.trial_seed})"
            if self.trials
            else ""
        )
        return f"{grasps}{trials}; {self.jobs} job(s)"

    def training_metadata(self) -> dict[str, Any]:
        """What a model file records about its simulated data (enough to regenerate it)."""
        meta: dict[str, Any] = {
            "data": "simulated cell",
            "objects": list(self.objects),
            "seeds": f"{self.seeds.start}:{self.seeds.stop}",
            "count": self.count,
            "grain_share": self.grain_share,
            "area": self.area,
            "area_range": _range_text(self.area_range),
        }
        if self.trials:
            meta["trials"] = {"tree": self.tree, "per_object": self.trials, "series_seed": self.trial_seed}
        return meta


def _range_text(bounds: tuple[float, float]) -> str:
    lo, hi = bounds
    return f"{lo:g}" if lo == hi else f"{lo:g}:{hi:g}"


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def add_sim_arguments(
    parser: argparse.ArgumentParser,
    default_seeds: str,
    *,
    default_trials: int = DEFAULT_TRAIN_TRIALS,
    default_trial_seed: int = DEFAULT_TRAIN_TRIAL_SEED,
) -> None:
    """The options that choose simulated frames (shared with train/evaluate-classifier). The trial
    frames' options are named as the trials command names them: --tree, --n, --seed."""
    objects = parser.add_argument(
        "--object",
        dest="objects",
        default="all",
        metavar="NAMES",
        help="objects of the catalogue, comma-separated, or 'all' (the default)",
    )
    renamed(parser, objects, "--objects")
    grasp = parser.add_argument_group("grasp frames")
    grasp.add_argument(
        "--seeds",
        default=default_seeds,
        metavar="START:STOP",
        help=f"seed range of the grasp frames, STOP excluded, 'none' for none (default {default_seeds})",
    )
    count = grasp.add_argument(
        "--frames-per-grasp",
        dest="count",
        type=inputs.number_option(ge=1, le=MAX_COUNT, integer=True),
        default=DEFAULT_COUNT,
        metavar="N",
        help=f"frames per grasp, 1..{MAX_COUNT} (default {DEFAULT_COUNT})",
    )
    renamed(grasp, count, "--count")
    grasp.add_argument(
        "--grain-share",
        type=inputs.number_option(ge=0, le=1),
        default=DEFAULT_GRAIN_SHARE,
        metavar="F",
        help=f"share of grasps with residual grains, 0..1 (default {DEFAULT_GRAIN_SHARE})",
    )
    grasp.add_argument(
        "--area",
        choices=AREAS,
        default="perception",
        help="squeeze grasp frames until this contact area reaches mpc.c_desired_px: the one the "
        "perception measures, as the MPC regulates it (the default), or the true one",
    )
    grasp.add_argument(
        "--area-range",
        default=DEFAULT_AREA_RANGE,
        metavar="LO:HI",
        help="factor on mpc.c_desired_px per grasp frame, log-uniform in LO:HI, or one number "
        f"(default {DEFAULT_AREA_RANGE}: the spread of the measured area at classify in trials)",
    )
    trial = parser.add_argument_group("trial frames (the classify frame of singulation trials)")
    trials = trial.add_argument(
        "--n",
        dest="trials",
        type=inputs.number_option(ge=0, le=MAX_TRIALS, integer=True),
        default=default_trials,
        metavar="N",
        help=f"trials per object, 0 for none, at most {MAX_TRIALS} (default {default_trials})",
    )
    renamed(trial, trials, "--trials")
    seed = trial.add_argument(
        "--seed",
        dest="trial_seed",
        type=inputs.number_option(ge=0, le=2**63 - 1, integer=True),
        default=default_trial_seed,
        metavar="S",
        help=f"the series seed of those trials, as trials --seed S (default {default_trial_seed})",
    )
    renamed(trial, seed, "--trial-seed")
    trial.add_argument(
        "--tree",
        default=DEFAULT_TREE,
        metavar="TREE",
        help=f"the tree those trials run (default {DEFAULT_TREE})",
    )
    parser.add_argument(
        "--jobs",
        type=inputs.number_option(ge=1, le=MAX_JOBS, integer=True),
        default=None,
        metavar="J",
        help=f"worker processes that render the frames, 1..{MAX_JOBS} (default: the cores, here {_cores()})",
    )


def parse_seeds(text: str) -> range:
    """``START:STOP`` (or a single seed, or ``none``) as a range; SimDataError if malformed."""
    if text.strip().lower() == "none":
        return range(0)
    shown = inputs.printable(repr(text), 60)
    try:
        if ":" in text:
            start, stop = (int(v) for v in text.split(":", 1))
        else:
            start = int(text)
            stop = start + 1
    except ValueError:
        raise SimDataError("--seeds", f"{shown}: expected START:STOP with integers, e.g. 0:40") from None
    if not 0 <= start < stop <= MAX_SEED:
        raise SimDataError("--seeds", f"{shown}: expected 0 <= START < STOP <= {MAX_SEED}")
    return range(start, stop)


def parse_area_range(text: str) -> tuple[float, float]:
    """``LO:HI`` (or one factor) as bounds; SimDataError unless 0 < LO <= HI <= 10."""
    try:
        parts = [float(v) for v in text.split(":")] if ":" in text else [float(text)] * 2
    except ValueError:
        parts = []
    if len(parts) != 2 or not 0 < parts[0] <= parts[1] <= 10:  # NaN fails every comparison
        raise SimDataError("--area-range", f"{inputs.printable(repr(text), 60)}: expected LO:HI (or one "
                                           "factor) with 0 < LO <= HI <= 10")
    return parts[0], parts[1]


def catalogue(config: dict[str, Any]) -> list[str]:
    """Object names of the configuration's ``objects:`` catalogue, in file order."""
    objects = config.get("objects")
    if not isinstance(objects, dict) or not objects:
        raise SimDataError("objects", "the configuration has no object catalogue (configs/objects.yaml)")
    return [str(name) for name in objects]


def sim_request(args: argparse.Namespace, config: dict[str, Any]) -> SimRequest:
    """The request from the command's options (their types and ranges checked by the parser);
    SimDataError naming the bad option."""
    known = catalogue(config)
    if args.objects.strip() == "all":
        names = known
    else:
        names = [n.strip() for n in args.objects.split(",") if n.strip()]
        unknown = [n for n in names if n not in known]
        if unknown or not names:
            shown = inputs.printable(repr(unknown[0]), 60) if unknown else "(none)"
            raise SimDataError("--object", f"unknown object {shown}; known: {', '.join(known)}")
    seeds = parse_seeds(args.seeds)
    area_range = parse_area_range(args.area_range)
    if not len(seeds) and not args.trials:
        raise SimDataError("--seeds", "--seeds none and --n 0: no simulated frames asked for")
    grasp_frames = len(names) * len(seeds) * args.count
    inputs.check_count(grasp_frames + len(names) * args.trials, "presses", "simulated frames",
                       "--seeds" if grasp_frames > inputs.CAPS.presses else "--n")
    if args.trials:
        _check_tree(args.tree, config)
    return SimRequest(
        tuple(names),
        seeds,
        args.count,
        args.grain_share,
        args.area,
        area_range,
        args.trials,
        args.trial_seed,
        args.tree,
        args.jobs or _cores(),
    )


def _check_tree(tree: str, config: dict[str, Any]) -> None:
    """The trial frames' tree must load and contain a ``classify`` skill (SimDataError if not)."""
    from bt_gripper.compose import tree_loader
    from bt_gripper.errors import InputError

    place = f"--tree {inputs.printable(tree, 200)}"
    try:
        loaded = tree_loader(config).load(tree)
    except InputError as exc:
        raise SimDataError(place, exc.diagnostics[0].message) from None
    skills = {getattr(getattr(n, "MANIFEST", None), "name", None) for n in loaded.iter_nodes()}
    if "classify" not in skills:
        raise SimDataError(place, "the tree has no classify skill, so no frame to collect")


def grains_for(name: str, seed: int, grain_share: float) -> int:
    """Residual grains of the grasp of ``name`` at ``seed`` (deterministic, independent of order)."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), 0x67A1])
    if rng.random() >= grain_share:
        return 0
    return int(rng.integers(GRAINS_WHEN_PRESENT[0], GRAINS_WHEN_PRESENT[1] + 1))


def setpoint_px(config: dict[str, Any]) -> float:
    """The contact area the MPC regulates to, ``mpc.c_desired_px`` (its one default is in
    configs/mpc.yaml): what grasp frames are squeezed to, times the grasp's area factor."""
    from bt_gripper.control.mpc_config import MpcConfig

    return float(MpcConfig.parse(config.get("mpc"), "mpc").c_desired_px)


def area_factor_for(name: str, seed: int, bounds: tuple[float, float]) -> float:
    """The setpoint factor of the grasp of ``name`` at ``seed``: log-uniform in ``bounds``."""
    lo, hi = bounds
    if lo == hi:
        return lo
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), 0xA4EA])
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
