"""Running many trials: in this process (``jobs == 1``) or across worker processes.

Each trial is independent (its own config, tree, robot and clock) and seeded by its spec, so
the results are the same for any number of jobs and any scheduling; they are returned in the
order of the specs, whatever order they finished in.

Ctrl-C stops the series cleanly: the trials that are running end as ``interrupted`` (the
runner in each process turns SIGINT into a stop at the end of its tick, halts the tree and
safe-stops the robot), the ones not started are cancelled, and what finished is returned with
``interrupted=True`` so that the caller can still write its report. SIGTERM to the parent does
the same.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from .plan import TrialSpec
from .trial import TrialResult, run_trial

log = logging.getLogger(__name__)

OnResult = Callable[[TrialSpec, TrialResult], None]


@dataclass
class SeriesOutcome:
    """The finished trials in spec order, and whether the series was cut short."""

    results: list[TrialResult]
    interrupted: bool


def _ignore_sigint() -> None:
    # Between trials a worker must not die of the terminal's Ctrl-C (that breaks the pool);
    # during a trial the runner installs its own handler and stops the run cleanly.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM stops the series like Ctrl-C, so that the workers are shut down, not orphaned."""
    try:
        saved = signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread: the caller handles stopping
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, saved)


def _broken(spec: TrialSpec, why: str) -> TrialResult:
    return TrialResult(
        tree=spec.tree_name,
        object=spec.object_name,
        index=spec.index,
        seed=spec.seed,
        outcome="error",
        held=False,
        reason=why,
    )


def run_series(
    specs: Sequence[TrialSpec],
    *,
    jobs: int = 1,
    on_result: OnResult | None = None,
    mp_context: Any = None,
) -> SeriesOutcome:
    """Run ``specs``; ``on_result(spec, result)`` is called as each trial finishes (any order).

    ``mp_context``: the multiprocessing context of the workers (default: the platform's).
    """
    if jobs <= 1 or len(specs) <= 1:
        return _run_here(specs, on_result)
    with _sigterm_as_interrupt():
        return _run_pool(specs, jobs, on_result, mp_context)


def _run_here(specs: Sequence[TrialSpec], on_result: OnResult | None) -> SeriesOutcome:
    results: list[TrialResult] = []
    try:
        for spec in specs:
            result = run_trial(spec)
            if result.outcome == "interrupted":
                return SeriesOutcome(results, True)
            results.append(result)
            if on_result is not None:
                on_result(spec, result)
    except KeyboardInterrupt:  # between trials: nothing is running
        return SeriesOutcome(results, True)
    return SeriesOutcome(results, False)


def _run_pool(
    specs: Sequence[TrialSpec], jobs: int, on_result: OnResult | None, mp_context: Any
) -> SeriesOutcome:
    context = mp_context or multiprocessing.get_context()
    by_index: dict[int, TrialResult] = {}
    interrupted = False
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(specs)), mp_context=context, initializer=_ignore_sigint
    )
    futures: dict[Future[TrialResult], int] = {}
    try:
        futures = {pool.submit(run_trial, spec): i for i, spec in enumerate(specs)}
        for future in as_completed(futures):
            i = futures[future]
            result = _result_of(future, specs[i])
            if result.outcome == "interrupted":  # a worker was signalled on its own
                interrupted = True
                continue
            by_index[i] = result
            if on_result is not None:
                on_result(specs[i], result)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if interrupted:
            for future in futures:
                future.cancel()
        try:
            pool.shutdown(wait=True, cancel_futures=True)
        except KeyboardInterrupt:  # a second Ctrl-C while the running trials wind down
            interrupted = True
    if interrupted:  # trials that finished while the series was winding down still count
        for future, i in futures.items():
            if i not in by_index and future.done() and not future.cancelled():
                result = _result_of(future, specs[i])
                if result.outcome != "interrupted":
                    by_index[i] = result
                    if on_result is not None:
                        with contextlib.suppress(KeyboardInterrupt):  # already stopping
                            on_result(specs[i], result)
    return SeriesOutcome([by_index[i] for i in sorted(by_index)], interrupted)


def _result_of(future: Future[TrialResult], spec: TrialSpec) -> TrialResult:
    try:
        return future.result()
    except BrokenProcessPool as exc:
        log.error("trial %s: its worker process died: %s", spec.trial_id, exc)
        return _broken(spec, f"the worker process running it died ({exc})")
    except Exception as exc:  # run_trial never raises; this is the pickling of its result
        return _broken(spec, f"{type(exc).__name__}: {exc}")
