"""Labelled frames from the simulated cell: grasp frames and the frames of singulation trials.

Renders what a :class:`~._sim_request.SimRequest` asks for, in ``--jobs`` worker processes with
results in a fixed order (see :mod:`._classifier_data` for what the two kinds of frames are).
"""

from __future__ import annotations

import copy
import functools
import importlib
import pkgutil
import signal
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_gripper.trials.progress import progress_bar

from ._sim_request import (
    TRIAL_MAX_SECONDS,
    SimDataError,
    SimRequest,
    area_factor_for,
    grains_for,
    setpoint_px,
)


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




GraspImages = Callable[..., list[tuple[np.ndarray, np.ndarray]]]
AreaMeasure = Callable[[np.ndarray, np.ndarray], float]


def grasp_images_function() -> GraspImages:
    """The simulated cell's ``grasp_images``, called with a command's plain config:
    ``render(object_name, *, seed, config, target_area_px, grains, count, measure_area)`` (the
    simulator takes the config's checked settings: checked again here, in about a millisecond,
    as a worker process holds a copy of the config)."""
    import drivers.sim.objects as package

    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        fn = getattr(module, "grasp_images", None)
        if callable(fn):
            return functools.partial(_with_settings, fn)
    raise SimDataError("drivers.sim.objects", "the simulated cell has no grasp_images()")


def _with_settings(fn: GraspImages, object_name: str, *, config: dict[str, Any], **kwargs: Any
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    from bt_gripper.engine.config import settings_of

    return fn(object_name, settings=settings_of(config), **kwargs)


def perception_area(config: dict[str, Any]) -> AreaMeasure:
    """``measure(frame, reference) -> px``: the contact area as the MPC's perception measures it.

    The detector (which prepares per-reference data) is rebuilt only when the reference changes.
    """
    from bt_gripper.perception.config import TactileConfig
    from bt_gripper.perception.reference import Reference
    from bt_gripper.tactile_files import contact_detector

    params = TactileConfig.parse(config.get("tactile"), "tactile")
    cache: list[tuple[np.ndarray, Any]] = []

    def measure(frame: np.ndarray, reference: np.ndarray) -> float:
        if not cache or cache[0][0] is not reference:
            # The configured method (method: depth with its calibration), as the MPC's reader.
            detector = contact_detector(Reference(reference.astype(np.float32), 1), params.contact,
                                        mm_per_px=params.mm_per_px)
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
    target_px = setpoint_px(config) * task.area_factor
    extra: dict[str, Any] = {}
    if task.area == "perception":
        extra["measure_area"] = perception_area(config)
    pairs = render(task.label, seed=task.seed, config=config, target_area_px=target_px, grains=task.grains,
                   count=task.count, **extra)
    return [SimFrame(task.label, "grasp", task.seed, k, f, r) for k, (f, r) in enumerate(pairs)]


_CAPTURED: list[tuple[np.ndarray, np.ndarray]] = []
"""The frame and reference the stand-in classify of the running trial took (one per process)."""
_REGISTRY: list[Any] = []


def _capture_registry() -> Any:
    """The built-in skills with ``classify`` replaced by a stand-in that captures its frame."""
    if _REGISTRY:
        return _REGISTRY[0]
    from bt_gripper.engine.registry import Registry, builtin_registry
    from bt_gripper.engine.skill import Skill
    from skills.classify import classified_frame

    builtin = builtin_registry()
    declared = builtin.manifest("classify")  # the stand-in takes classify's parameters and ports

    class CaptureFrame(Skill):
        """``classify`` for data collection: takes the frame classify would read and ends the run.

        Returns FAILURE "frame captured" (so that the tree stops there), or FAILURE without a
        capture when there is no reference on the blackboard.
        """

        MANIFEST = declared

        def on_start(self) -> Any:
            inputs = classified_frame(self)
            if inputs is None:
                return self.fail("no tactile.reference to capture the frame with")
            frame, reference = inputs
            _CAPTURED.append((np.array(frame.image), np.array(reference)))
            return self.fail("frame captured")

        def on_running(self) -> Any:  # pragma: no cover - on_start always finishes
            return self.status

    registry = Registry()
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
    progress: bool = False,
    on_missing: Callable[[str, str], None] | None = None,
) -> Iterator[SimFrame]:
    """Every frame of the request, in a fixed order (module docstring).

    ``progress``: a progress bar on a terminal's stderr over the grasps and trials; ``on_missing(
    name, why)`` is told about each trial that gave no frame (the object was not held up to
    classify).
    """
    tasks = _tasks(request)
    bar = progress_bar(len(tasks), "frames", unit="task") if progress else None
    try:
        for task, frames, why in _ordered(tasks, config, request.jobs):
            if bar is not None:
                bar.set_postfix_str(f"{task.label} ({'trial' if isinstance(task, _Trial) else 'grasp'})")
                bar.update(1)
            if why is not None and on_missing is not None and isinstance(task, _Trial):
                on_missing(f"{task.label} trial {task.index} (seed {task.seed})", why)
            yield from frames
    finally:
        if bar is not None:
            bar.close()


def sim_triples(
    request: SimRequest,
    config: dict[str, Any],
    names: list[str],
    *,
    sources: list[str] | None = None,
    progress: bool = False,
    on_missing: Callable[[str, str], None] | None = None,
) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """Simulated ``(label, frame, reference)``; appends each frame's name to ``names`` (and its
    source, ``grasp`` or ``trial``, to ``sources``)."""
    for item in sim_frames(request, config, progress=progress, on_missing=on_missing):
        names.append(item.name)
        if sources is not None:
            sources.append(item.source)
        yield item.label, item.frame, item.reference
