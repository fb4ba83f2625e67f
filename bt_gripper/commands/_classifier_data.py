"""Where the classifier commands get labelled frames: data folders and the simulated cell.

Shared by ``train-classifier``, ``evaluate-classifier`` and ``render-dataset``. A source yields
``(label, frame, reference)`` triples and appends a name for each frame (its file, or object and
seed) to a list the caller keeps, so that errors and reports can say which frame they mean.

The simulated cell gives two kinds of frames, both labelled by the object the cell was set up
with (the only place the true object is used):

- **grasp frames** (``--seeds``, ``--count``): for each object of the catalogue (``objects:``)
  and each seed of the range, ``grasp_images`` in ``drivers.sim.objects`` holds the object at a
  seeded random roll, twist and offset and renders ``count`` frames with their no-contact
  references. The squeeze is set as a trial sets it: by default (``--area perception``) until
  the contact area that the *perception* measures (``ContactDetector`` with the config's
  ``tactile.contact``, the quantity the MPC regulates to ``mpc.c_desired_px``) reaches the
  setpoint times a factor drawn per grasp, log-uniformly from ``--area-range`` (default 0.35
  to 1.8: at the classify step of held singulation trials the measured area spans about 0.3 to
  1.8 times the setpoint, as a rolling nut or strawberry, a soft ball or grains pull it off
  while the MPC follows); ``--area true`` uses the true contact area instead. In a
  ``grain_share`` of the grasps 1 to 3 residual rice grains stay between gel and object. Grains
  and area factor are drawn per object and seed, so independent of order and range. Cheap
  (about 40 ms a frame), so they cover many poses.
- **trial frames** (``--trials``, ``--trial-seed``, ``--tree``): the frame the ``classify`` skill
  reads in a real run of the singulation tree in the simulated cell: buried, grasped by the MPC,
  lifted, rubbed, with the grains the rub left, the roll and offset the strokes gave and the
  servos' turn for small objects. Trial ``i`` of object ``o`` uses the seed
  ``trial_seed(S, o, i)`` of the ``trials`` command (``bt_gripper.trials.plan``) with series seed
  ``S = --trial-seed``, so ``main.py trials --seed S`` replays the same scenes. The tree runs
  with ``classify`` replaced by a stand-in with the same manifest that takes the frame and the
  blackboard's ``tactile.reference`` and ends the run (nothing after classify matters, and no
  model is needed to collect data for one). Trials in which the object is not held up to
  classify give no frame; they are counted and listed. About 1.3 s of CPU a trial.

Both kinds are rendered by ``--jobs`` worker processes (results in a fixed order whatever the
number of jobs, so the same command gives the same frames); grasp frames first, then trial
frames, each object by object in catalogue order.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import os
import pkgutil
import signal
import sys
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_TRAIN_SEEDS = "0:100"
DEFAULT_COUNT = 1
DEFAULT_GRAIN_SHARE = 0.5
GRAINS_WHEN_PRESENT = (1, 3)
"""Residual grains of a grasp that has them: drawn per seed from this range (inclusive)."""
AREAS = ("perception", "true")
DEFAULT_AREA_RANGE = "0.35:1.8"
DEFAULT_C_DESIRED_PX = 5500.0
"""The setpoint grasp_images uses when the config has no ``mpc.c_desired_px``."""
DEFAULT_TREE = "singulation.yaml"
DEFAULT_TRAIN_TRIALS = 20
DEFAULT_TRAIN_TRIAL_SEED = 7001
"""Series seed of the shipped model's trial frames; evaluate in-trial with any other."""
TRIAL_MAX_SECONDS = 180.0
"""Tree time a data-collecting trial may take (a singulation reaches classify in ~25 s)."""
SOURCES = ("grasp", "trial")


class SimDataError(ValueError):
    """Bad request for simulated data (unknown object, empty seed range, ...)."""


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


@dataclass(frozen=True)
class SimFrame:
    """One labelled simulated frame and where it came from."""

    label: str
    source: str  # "grasp" or "trial"
    seed: int
    index: int  # frame k of the grasp, or the trial's index
    frame: np.ndarray
    reference: np.ndarray

    @property
    def name(self) -> str:
        if self.source == "trial":
            return f"{self.label} trial {self.index} (seed {self.seed})"
        return f"{self.label} seed {self.seed} frame {self.index}"

    @property
    def stem(self) -> str:
        """File name (without suffix) in a data folder."""
        if self.source == "trial":
            return f"t{self.index:03d}_{self.seed}"
        return f"s{self.seed:05d}_{self.index}"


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
        help=f"seed range of the grasp frames, STOP excluded, 'none' for none (default {default_seeds})",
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
    parser.add_argument(
        "--area",
        choices=AREAS,
        default="perception",
        help="squeeze grasp frames until this contact area reaches mpc.c_desired_px: the one the "
        "perception measures, as the MPC regulates it (default), or the true one",
    )
    parser.add_argument(
        "--area-range",
        default=DEFAULT_AREA_RANGE,
        metavar="LO:HI",
        help="factor on mpc.c_desired_px per grasp frame, log-uniform in LO:HI, or one number "
        f"(default {DEFAULT_AREA_RANGE}: the spread of the measured area at classify in trials)",
    )
    parser.add_argument(
        "--trials",
        type=int,
        default=default_trials,
        metavar="N",
        help=f"also the classify frame of N singulation trials per object, 0 for none "
        f"(default {default_trials})",
    )
    parser.add_argument(
        "--trial-seed",
        type=int,
        default=default_trial_seed,
        metavar="S",
        help=f"series seed of those trials, as trials --seed S (default {default_trial_seed})",
    )
    parser.add_argument(
        "--tree",
        default=DEFAULT_TREE,
        metavar="TREE",
        help=f"the tree those trials run (default {DEFAULT_TREE})",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="J",
        help=f"worker processes that render the frames (default: the cores, here {_cores()})",
    )


def parse_seeds(text: str) -> range:
    """``START:STOP`` (or a single seed, or ``none``) as a range; SimDataError if malformed."""
    if text.strip().lower() == "none":
        return range(0)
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


def parse_area_range(text: str) -> tuple[float, float]:
    """``LO:HI`` (or one factor) as bounds; SimDataError unless 0 < LO <= HI <= 10."""
    try:
        parts = [float(v) for v in text.split(":")] if ":" in text else [float(text)] * 2
    except ValueError:
        parts = []
    if len(parts) != 2 or not 0 < parts[0] <= parts[1] <= 10:
        raise SimDataError(f"--area-range {text!r}: expected LO:HI (or one factor) with 0 < LO <= HI <= 10")
    return parts[0], parts[1]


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
    if args.area not in AREAS:
        raise SimDataError(f"--area: expected one of {', '.join(AREAS)}, got {args.area!r}")
    if not 0 <= args.trials <= 1000:
        raise SimDataError(f"--trials: expected 0..1000, got {args.trials}")
    if args.trial_seed < 0:
        raise SimDataError(f"--trial-seed: expected an integer >= 0, got {args.trial_seed}")
    if args.jobs is not None and args.jobs < 1:
        raise SimDataError(f"--jobs: expected an integer >= 1, got {args.jobs}")
    seeds = parse_seeds(args.seeds)
    area_range = parse_area_range(args.area_range)
    if not len(seeds) and not args.trials:
        raise SimDataError("--seeds none and --trials 0: no simulated frames asked for")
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
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.registry import builtin_registry
    from bt_gripper.errors import InputError

    try:
        loaded = TreeLoader(builtin_registry(), config).load(tree)
    except InputError as exc:
        raise SimDataError(f"--tree {tree}: {exc}") from None
    skills = {getattr(getattr(n, "MANIFEST", None), "name", None) for n in loaded.iter_nodes()}
    if "classify" not in skills:
        raise SimDataError(f"--tree {tree}: the tree has no classify skill, so no frame to collect")


def grains_for(name: str, seed: int, grain_share: float) -> int:
    """Residual grains of the grasp of ``name`` at ``seed`` (deterministic, independent of order)."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), 0x67A1])
    if rng.random() >= grain_share:
        return 0
    return int(rng.integers(GRAINS_WHEN_PRESENT[0], GRAINS_WHEN_PRESENT[1] + 1))


def area_factor_for(name: str, seed: int, bounds: tuple[float, float]) -> float:
    """The setpoint factor of the grasp of ``name`` at ``seed``: log-uniform in ``bounds``."""
    lo, hi = bounds
    if lo == hi:
        return lo
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), 0xA4EA])
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


GraspImages = Callable[..., list[tuple[np.ndarray, np.ndarray]]]
AreaMeasure = Callable[[np.ndarray, np.ndarray], float]


def grasp_images_function() -> GraspImages:
    """The simulated cell's ``grasp_images(object_name, *, seed, config, grains, count, measure_area)``."""
    import drivers.sim.objects as package

    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        fn = getattr(module, "grasp_images", None)
        if callable(fn):
            return fn
    raise SimDataError("the simulated cell has no grasp_images() in drivers.sim.objects")


def perception_area(config: dict[str, Any]) -> AreaMeasure:
    """``measure(frame, reference) -> px``: the contact area as the MPC's perception measures it.

    The detector (which prepares per-reference data) is rebuilt only when the reference changes.
    """
    from bt_gripper.perception.config import TactileConfig
    from bt_gripper.perception.contact import ContactDetector
    from bt_gripper.perception.reference import Reference

    params = TactileConfig.from_config(config)
    cache: list[tuple[np.ndarray, Any]] = []

    def measure(frame: np.ndarray, reference: np.ndarray) -> float:
        if not cache or cache[0][0] is not reference:
            detector = ContactDetector(
                Reference(reference.astype(np.float32), 1), params.contact, mm_per_px=params.mm_per_px
            )
            cache[:] = [(reference, detector)]
        return float(cache[0][1].measure(frame).area_px)

    return measure


# --------------------------------------------------------------------------- the work items


@dataclass(frozen=True)
class _Grasp:
    label: str
    seed: int
    grains: int
    count: int
    area: str
    area_factor: float


@dataclass(frozen=True)
class _Trial:
    label: str
    index: int
    seed: int
    tree: str


def _render_grasp(config: dict[str, Any], task: _Grasp) -> list[SimFrame]:
    render = grasp_images_function()
    if task.area_factor != 1.0:
        mpc = config.get("mpc")
        mpc = dict(mpc) if isinstance(mpc, dict) else {}
        mpc["c_desired_px"] = float(mpc.get("c_desired_px", DEFAULT_C_DESIRED_PX)) * task.area_factor
        config = {**config, "mpc": mpc}  # grasp_images copies the config before it uses it
    extra: dict[str, Any] = {}
    if task.area == "perception":
        extra["measure_area"] = perception_area(config)
    pairs = render(task.label, seed=task.seed, config=config, grains=task.grains, count=task.count, **extra)
    return [SimFrame(task.label, "grasp", task.seed, k, f, r) for k, (f, r) in enumerate(pairs)]


_CAPTURED: list[tuple[np.ndarray, np.ndarray]] = []
"""The frame and reference the stand-in classify of the running trial took (one per process)."""
_REGISTRY: list[Any] = []


def _capture_registry() -> Any:
    """The built-in skills with ``classify`` replaced by a stand-in that captures its frame."""
    if _REGISTRY:
        return _REGISTRY[0]
    from bt_gripper.engine.registry import SkillRegistry, builtin_registry
    from skills.classify import Classify, reference_image

    class CaptureFrame(Classify):
        """``classify`` for data collection: takes the frame classify would read and ends the run.

        Returns FAILURE "frame captured" (so that the tree stops there), or FAILURE without a
        capture when there is no reference on the blackboard.
        """

        def on_start(self) -> Any:
            reference = self.read("reference")
            if reference is None:
                return self.fail("no tactile.reference to capture the frame with")
            frame = self.robot.tactile.latest()
            _CAPTURED.append((np.array(frame.image), np.array(reference_image(reference))))
            return self.fail("frame captured")

    builtin = builtin_registry()
    registry = SkillRegistry()
    for name in builtin.names():
        registry.register(CaptureFrame if name == "classify" else builtin.get(name))
    _REGISTRY.append(registry)
    return registry


def _run_trial(config: dict[str, Any], task: _Trial) -> tuple[list[SimFrame], str | None]:
    """The classify frame of one trial, or ([], why there is none)."""
    from bt_gripper import app
    from bt_gripper.engine.clock import VirtualClock
    from bt_gripper.engine.config import Config
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.records import Recorder

    data = copy.deepcopy(config)
    data["seed"] = task.seed
    data.setdefault("sim", {})["object"] = task.label
    cfg = Config(data)
    tree = TreeLoader(_capture_registry(), data).load(task.tree)
    _CAPTURED.clear()
    done = app.execute(
        tree, cfg, clock=VirtualClock(), recorder=Recorder(None), max_seconds=TRIAL_MAX_SECONDS
    )
    if not _CAPTURED:
        failure = done.result.failure
        why = failure.one_line() if failure else (done.runner.stop_reason if done.runner else None)
        return [], why or done.result.outcome
    frame, reference = _CAPTURED.pop()
    return [SimFrame(task.label, "trial", task.seed, task.index, frame, reference)], None


_WORKER_CONFIG: dict[str, Any] = {}


def _init_worker(config: dict[str, Any]) -> None:
    # The parent handles Ctrl-C (it cancels the rest); a worker must not die of it mid-trial.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_CONFIG.clear()
    _WORKER_CONFIG.update(config)


def _work(task: _Grasp | _Trial, config: dict[str, Any] | None = None) -> tuple[list[SimFrame], str | None]:
    cfg = _WORKER_CONFIG if config is None else config
    if isinstance(task, _Trial):
        return _run_trial(cfg, task)
    return _render_grasp(cfg, task), None


def _ordered(
    tasks: list[_Grasp | _Trial], config: dict[str, Any], jobs: int
) -> Iterator[tuple[_Grasp | _Trial, list[SimFrame], str | None]]:
    """Each task's result in task order; ``jobs`` processes with a bounded window (memory)."""
    if jobs <= 1 or len(tasks) <= 1:
        for task in tasks:
            frames, why = _work(task, config)
            yield task, frames, why
        return
    from bt_gripper.trials.executor import process_context  # one start method for every pool

    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)),
        mp_context=process_context(),
        initializer=_init_worker,
        initargs=(config,),
    )
    window: deque[tuple[_Grasp | _Trial, Future[tuple[list[SimFrame], str | None]]]] = deque()
    pending = iter(tasks)
    try:
        for task in pending:
            window.append((task, pool.submit(_work, task)))
            if len(window) >= 4 * jobs:
                break
        while window:
            task, future = window.popleft()
            frames, why = future.result()
            nxt = next(pending, None)
            if nxt is not None:
                window.append((nxt, pool.submit(_work, nxt)))
            yield task, frames, why
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _tasks(request: SimRequest) -> list[_Grasp | _Trial]:
    from bt_gripper.trials.plan import trial_seed

    tasks: list[_Grasp | _Trial] = [
        _Grasp(
            name,
            seed,
            grains_for(name, seed, request.grain_share),
            request.count,
            request.area,
            area_factor_for(name, seed, request.area_range),
        )
        for name in request.objects
        for seed in request.seeds
    ]
    tasks += [
        _Trial(name, i, trial_seed(request.trial_seed, name, i), request.tree)
        for name in request.objects
        for i in range(request.trials)
    ]
    return tasks


def sim_frames(
    request: SimRequest,
    config: dict[str, Any],
    *,
    progress: Callable[[str], None] | None = None,
    on_missing: Callable[[str, str], None] | None = None,
) -> Iterator[SimFrame]:
    """Every frame of the request, in a fixed order (module docstring).

    ``progress(text)`` is told when a new object's frames of a kind begin; ``on_missing(name,
    why)`` about each trial that gave no frame (the object was not held up to classify).
    """
    last: tuple[str, str] | None = None
    for task, frames, why in _ordered(_tasks(request), config, request.jobs):
        kind = "trial" if isinstance(task, _Trial) else "grasp"
        if progress is not None and (kind, task.label) != last:
            progress(f"{task.label} ({kind} frames)")
        last = (kind, task.label)
        if why is not None and on_missing is not None and isinstance(task, _Trial):
            on_missing(f"{task.label} trial {task.index} (seed {task.seed})", why)
        yield from frames


def sim_triples(
    request: SimRequest,
    config: dict[str, Any],
    names: list[str],
    *,
    sources: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
    on_missing: Callable[[str, str], None] | None = None,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """Simulated ``(label, frame, reference)``; appends each frame's name to ``names`` (and its
    source, ``grasp`` or ``trial``, to ``sources``)."""
    for item in sim_frames(request, config, progress=progress, on_missing=on_missing):
        names.append(item.name)
        if sources is not None:
            sources.append(item.source)
        yield item.label, item.frame, item.reference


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


def print_progress(text: str) -> None:
    """Progress line on stderr."""
    print(f"  {text} ...", file=sys.stderr, flush=True)


def print_missing(missing: Iterable[tuple[str, str]], limit: int = 10) -> None:
    """The trials that gave no frame, for a person."""
    items = list(missing)
    if not items:
        return
    print(f"  {len(items)} trial(s) did not hold the object up to classify (no frame):")
    for name, why in items[:limit]:
        print(f"    {name}: {why}")
    if len(items) > limit:
        print(f"    ... {len(items) - limit} more")
