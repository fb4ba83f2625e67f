"""Where the classifier commands get labelled frames: data folders and the simulated cell.

Shared by ``train-classifier``, ``evaluate-classifier`` and ``render-dataset``. A source yields
``(label, frame, reference)`` triples and appends a name for each frame (its file, or object and
seed) to a list the caller keeps, so that errors and reports can say which frame they mean.

Simulated frames: for each object of the catalogue (``objects:``) and each seed of the range, the
simulated cell grasps the object (``grasp_images`` in ``drivers.sim.objects``) and renders
``count`` frames with their no-contact references; in a ``grain_share`` of the grasps (chosen
per object and seed, so independent of order and range) 1 to 3 residual rice grains stay between
gel and object, as after a short rub.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_TRAIN_SEEDS = "0:40"
DEFAULT_COUNT = 2
DEFAULT_GRAIN_SHARE = 0.5
GRAINS_WHEN_PRESENT = (1, 3)
"""Residual grains of a grasp that has them: drawn per seed from this range (inclusive)."""


class SimDataError(ValueError):
    """Bad request for simulated data (unknown object, empty seed range, ...)."""


@dataclass(frozen=True)
class SimRequest:
    """Which simulated frames to render."""

    objects: tuple[str, ...]
    seeds: range
    count: int = DEFAULT_COUNT
    grain_share: float = DEFAULT_GRAIN_SHARE

    def describe(self) -> str:
        return (
            f"{len(self.objects)} objects x seeds {self.seeds.start}:{self.seeds.stop} x {self.count} "
            f"frames, grains in {self.grain_share:.0%} of the grasps"
        )


def add_sim_arguments(parser: argparse.ArgumentParser, default_seeds: str) -> None:
    """The options that choose simulated frames (shared with train/evaluate-classifier)."""
    parser.add_argument(
        "--objects",
        default="all",
        metavar="NAMES",
        help="objects of the catalogue, comma-separated, or 'all' (default)",
    )
    parser.add_argument(
        "--seeds",
        default=default_seeds,
        metavar="START:STOP",
        help=f"seed range of the grasps, STOP excluded (default {default_seeds})",
    )
    parser.add_argument(
        "--count",
        type=int,
        default=DEFAULT_COUNT,
        metavar="N",
        help=f"frames per grasp (default {DEFAULT_COUNT})",
    )
    parser.add_argument(
        "--grain-share",
        type=float,
        default=DEFAULT_GRAIN_SHARE,
        metavar="F",
        help=f"share of grasps with residual grains, 0..1 (default {DEFAULT_GRAIN_SHARE})",
    )


def parse_seeds(text: str) -> range:
    """``START:STOP`` (or a single seed) as a range; SimDataError if malformed or empty."""
    try:
        if ":" in text:
            start, stop = (int(v) for v in text.split(":", 1))
        else:
            start = int(text)
            stop = start + 1
    except ValueError:
        raise SimDataError(f"--seeds {text!r}: expected START:STOP with integers, e.g. 0:40") from None
    if stop <= start or start < 0:
        raise SimDataError(f"--seeds {text!r}: expected 0 <= START < STOP")
    return range(start, stop)


def catalogue(config: dict[str, Any]) -> list[str]:
    """Object names of the configuration's ``objects:`` catalogue, in file order."""
    objects = config.get("objects")
    if not isinstance(objects, dict) or not objects:
        raise SimDataError("objects: the configuration has no object catalogue (configs/objects.yaml)")
    return [str(name) for name in objects]


def sim_request(args: argparse.Namespace, config: dict[str, Any]) -> SimRequest:
    """The request from the command's options; SimDataError naming the bad option."""
    known = catalogue(config)
    if args.objects.strip() == "all":
        names = known
    else:
        names = [n.strip() for n in args.objects.split(",") if n.strip()]
        unknown = [n for n in names if n not in known]
        if unknown or not names:
            raise SimDataError(
                f"--objects: unknown object {unknown[0] if unknown else '(none)'!r}; "
                f"known: {', '.join(known)}"
            )
    if not 1 <= args.count <= 100:
        raise SimDataError(f"--count: expected 1..100, got {args.count}")
    if not 0.0 <= args.grain_share <= 1.0:
        raise SimDataError(f"--grain-share: expected 0..1, got {args.grain_share}")
    return SimRequest(tuple(names), parse_seeds(args.seeds), args.count, args.grain_share)


def grains_for(name: str, seed: int, grain_share: float) -> int:
    """Residual grains of the grasp of ``name`` at ``seed`` (deterministic, independent of order)."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), 0x67A1])
    if rng.random() >= grain_share:
        return 0
    return int(rng.integers(GRAINS_WHEN_PRESENT[0], GRAINS_WHEN_PRESENT[1] + 1))


GraspImages = Callable[..., list[tuple[np.ndarray, np.ndarray]]]


def grasp_images_function() -> GraspImages:
    """The simulated cell's ``grasp_images(object_name, *, seed, config, grains, count)``."""
    import drivers.sim.objects as package

    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        fn = getattr(module, "grasp_images", None)
        if callable(fn):
            return fn
    raise SimDataError("the simulated cell has no grasp_images() in drivers.sim.objects")


def sim_samples(
    request: SimRequest,
    config: dict[str, Any],
    *,
    progress: Callable[[str], None] | None = None,
) -> Iterator[tuple[str, int, int, np.ndarray, np.ndarray]]:
    """``(label, seed, k, frame, reference)`` for every grasp of the request, in a fixed order."""
    render = grasp_images_function()
    for name in request.objects:
        if progress is not None:
            progress(name)
        for seed in request.seeds:
            grains = grains_for(name, seed, request.grain_share)
            pairs = render(name, seed=seed, config=config, grains=grains, count=request.count)
            for k, (frame, reference) in enumerate(pairs):
                yield name, seed, k, frame, reference


def sim_triples(
    request: SimRequest,
    config: dict[str, Any],
    names: list[str],
    *,
    progress: Callable[[str], None] | None = None,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """Simulated ``(label, frame, reference)``; appends ``"<object> seed <s> frame <k>"`` to names."""
    for label, seed, k, frame, reference in sim_samples(request, config, progress=progress):
        names.append(f"{label} seed {seed} frame {k}")
        yield label, frame, reference


def folder_triples(
    root: Path,
    names: list[str],
    command: str,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, frame, reference)`` of a data folder; appends each frame's path to names."""
    from bt_gripper.classify.dataset import ImageCache, scan

    samples = scan(root)
    print(f"{command}: {len(samples)} frames in {root}")
    cache = ImageCache()
    for sample in samples:
        names.append(str(sample.frame_path))
        frame, reference = cache.load(sample)
        yield sample.label, frame, reference


def print_progress(name: str) -> None:
    """Progress line on stderr (one per object)."""
    print(f"  {name} ...", file=sys.stderr, flush=True)
