"""Where many trials run: this process, a local process pool, or a Dask distributed cluster.

One layer under ``trials`` and ``sweep``:

- ``jobs == 1`` and no cluster: one after the other in this process;
- ``jobs > 1``: a process pool on this machine (the default of both commands);
- ``--cluster local:N``: a Dask distributed cluster of N single-threaded worker processes
  started here for the series and closed after it;
- ``--cluster ADDRESS`` (``tcp://host:8786`` or ``host:8786``): an existing Dask scheduler
  and its workers (docs/sweeps.md), which has ``--cluster-timeout`` seconds to answer.

A :class:`DaskSession` is opened by the command before it writes anything, so that a cluster
that cannot be reached or started is one line (:class:`ClusterError`), and Dask's INFO lines
are shown only with ``-v``.

Every worker process is started with :data:`START_METHOD` (spawn): the pool, the local
cluster and the classifier's data pool alike, so that no code path works only because a
forked child inherited its parent's state. A trial's result depends only on its spec, so the
same specs give the same results on every executor and in any scheduling order.

Trials are handed out in plan order, one per worker process at a time (the pool's processes,
the cluster's worker threads), so that stopping is quick and a death is charged to the trial
that was running. A worker process that dies while running a trial costs that trial one
attempt: it is run again once (in a fresh process of its own on the pool, so that the death of
a neighbour is not held against it); if it dies again it is recorded with outcome
:data:`INFRASTRUCTURE`, which is not a task outcome and is left out of every count.

SIGINT (and SIGTERM) in the main thread stops the series: nothing more is scheduled, the trials
in flight are waited for and kept; a second SIGINT cancels them. In this process (``jobs == 1``)
the runner stops the trial at the end of its tick instead (outcome ``interrupted``, not kept).
Ctrl-C at a terminal also reaches the pool's workers, whose runners then stop their trials the
same way. Either way the caller gets what finished with ``interrupted=True`` when some trial is
missing, and the outcome says which signal came, whenever it came (the commands exit 130 after
SIGINT, 143 after SIGTERM): a signal pending in an enclosing :class:`~..interrupts.held` block
when the series begins stops it before its first trial, and no signal is lost, also one that
came while a result was being recorded or the workers were being shut down.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import os
import re
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from ..interrupts import Interrupted, held, pending, raising, signal_of
from .plan import TrialSpec
from .trial import TrialResult, run_trial

log = logging.getLogger(__name__)

#: The start method of every worker process we start (pool, local cluster, classifier data).
START_METHOD = "spawn"
#: The outcome of a trial whose worker died on both attempts: the infrastructure failed, the
#: task did not; such a trial enters no success count (``trial.NOT_RUN``).
INFRASTRUCTURE = "infrastructure"
#: Runs of a trial after its worker died under it.
RETRIES = 1
#: How often the Dask backend asks the scheduler how many worker threads are up, s.
DASK_SLOTS_EVERY_S = 1.0
#: How long the workers of a pool that is shut down have to exit before they are killed, s.
EXIT_GRACE_S = 3.0

OnResult = Callable[[TrialSpec, TrialResult], None]
Task = Callable[[TrialSpec], TrialResult]


def process_context() -> Any:
    """The multiprocessing context of every worker process (:data:`START_METHOD`)."""
    return multiprocessing.get_context(START_METHOD)


@dataclass
class SeriesOutcome:
    """The finished trials in spec order, whether the series was cut short (some trial is
    missing), and the first signal that came while it ran (SIGINT or SIGTERM, for the exit status
    130 or 143; 0: none), also when it came too late to cut anything."""

    results: list[TrialResult]
    interrupted: bool
    signum: int = 0


# -- --cluster -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Cluster:
    """``--cluster``: a local cluster of ``workers`` processes, or the scheduler at ``address``."""

    address: str | None = None
    workers: int = 0

    @property
    def local(self) -> bool:
        return self.address is None

    def describe(self) -> str:
        if self.local:
            return f"a local Dask cluster of {self.workers} worker(s)"
        return f"the Dask cluster at {self.address}"


#: Worker processes of ``local:N`` at most (each is a Python process of a few hundred MB).
MAX_LOCAL_WORKERS = 256
#: How long a scheduler has to answer by default, s (``--cluster-timeout``).
CONNECT_TIMEOUT_S = 5.0
_SCHEMES = ("tcp", "tls", "ws", "wss")
_HOST_RE = re.compile(r"^(?:[A-Za-z0-9](?:[A-Za-z0-9.\-]{0,251}[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\])$")


def parse_cluster(text: str) -> Cluster:
    """``local:N`` or a scheduler address ``[SCHEME://]HOST:PORT``; raises ValueError saying
    what is expected."""
    value = text.strip()
    if value == "local" or value.startswith("local:"):
        count = value.partition(":")[2]
        if not (count.isdigit() and count.isascii()) or not 1 <= int(count) <= MAX_LOCAL_WORKERS:
            raise ValueError(
                f"--cluster {text}: expected local:N with 1 <= N <= {MAX_LOCAL_WORKERS} workers, e.g. local:2"
            )
        return Cluster(None, int(count))
    scheme, sep, rest = value.rpartition("://")
    if sep and scheme not in _SCHEMES:
        raise ValueError(
            f"--cluster {text}: '{scheme}://' is no Dask scheduler address; expected local:N or "
            f"{'|'.join(_SCHEMES)}://HOST:PORT, e.g. tcp://10.0.0.5:8786"
        )
    host, colon, port = rest.rpartition(":")
    if not colon or not _HOST_RE.match(host) or not (port.isdigit() and port.isascii()):
        raise ValueError(
            f"--cluster {text}: expected local:N or a Dask scheduler address HOST:PORT like tcp://10.0.0.5:8786"
        )
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"--cluster {text}: the port must be in 1..65535, got {int(port)}")
    return Cluster(f"{scheme or 'tcp'}://{host}:{int(port)}", 0)


def cluster_option(text: str) -> Cluster:
    """An argparse ``type=`` for ``--cluster`` (a bad value is one usage line, exit 2)."""
    import argparse

    try:
        return parse_cluster(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--cluster {text}: ")) from None


def cluster_available() -> bool:
    """Whether Dask distributed is installed (``pip install -e '.[cluster]'``)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


# -- the worker side -------------------------------------------------------------------------------
_PREPARED: list[bool] = []


def _prepare_worker() -> None:
    """What a fresh worker process needs before its first trial: to end when its parent does."""
    if _PREPARED:
        return
    _exit_with_parent()
    _PREPARED.append(True)


def _exit_with_parent(period_s: float = 0.5) -> None:
    """End this worker process when the process that started it is gone.

    A killed ``sweep`` (SIGKILL, a crash) cannot shut its pool down, and a spawned worker
    holds both ends of its task queue, so it would wait for work forever.
    """
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(period_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _ignore_sigint() -> None:
    # Between trials a worker must not die of the terminal's Ctrl-C (that breaks the pool);
    # during a trial the runner installs its own handler and stops the run cleanly.
    with contextlib.suppress(ValueError):  # not the main thread (a Dask worker's task thread)
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_signals() -> None:
    _ignore_sigint()
    # A pool worker dies of SIGTERM, as the pool expects when it ends its workers (during a
    # trial the runner stops the run at the end of the tick instead). Not Interrupted, as
    # main.py would have it: raised in the middle of sending a result back, it leaves the
    # pool's pipe half written.
    with contextlib.suppress(ValueError):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _pool_initializer() -> None:
    _worker_signals()
    _prepare_worker()


def run_in_worker(task: Task, spec: TrialSpec) -> TrialResult:
    """Run ``task(spec)`` in a worker process (prepared on first use); what the executors submit."""
    _prepare_worker()
    return task(spec)


def _died(spec: TrialSpec, why: str, attempts: int) -> TrialResult:
    return TrialResult(
        tree=spec.tree_name,
        object=spec.object_name,
        index=spec.index,
        seed=spec.seed,
        outcome=INFRASTRUCTURE,
        held=False,
        reason=f"its worker process died on all {attempts} attempts ({why})",
    )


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


# -- backends --------------------------------------------------------------------------------------
class _Backend:
    """Submit trials, wait for some, tell a result from a dead worker, cancel, close."""

    capacity = 1  # trials in flight at most

    def submit(self, spec: TrialSpec, attempt: int) -> Any:
        raise NotImplementedError

    def wait(self, futures: list[Any], timeout_s: float) -> list[Any]:
        raise NotImplementedError

    def outcome(self, future: Any) -> tuple[str, Any]:
        """("ok", result), ("died", why), ("error", why) or ("interrupted", signum)."""
        raise NotImplementedError

    def cancel(self, futures: list[Any]) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _Pool(_Backend):
    """A process pool; a trial that lost its worker runs again in a process of its own."""

    def __init__(self, jobs: int, task: Task, context: Any) -> None:
        self.capacity = jobs
        self.task = task
        self.context = context
        self.shared = self._new(jobs)
        self.isolated: dict[cf.Future[TrialResult], cf.ProcessPoolExecutor] = {}

    def _new(self, workers: int) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=self.context, initializer=_pool_initializer
        )

    def submit(self, spec: TrialSpec, attempt: int) -> cf.Future[TrialResult]:
        if attempt == 0:
            if getattr(self.shared, "_broken", False):  # a worker died: the pool is gone
                _shut(self.shared)
                self.shared = self._new(self.capacity)
            return self.shared.submit(run_in_worker, self.task, spec)
        alone = self._new(1)
        future = alone.submit(run_in_worker, self.task, spec)
        self.isolated[future] = alone
        return future

    def wait(self, futures: list[Any], timeout_s: float) -> list[Any]:
        done, _ = cf.wait(futures, timeout=timeout_s, return_when=cf.FIRST_COMPLETED)
        return [f for f in futures if f in done]

    def outcome(self, future: cf.Future[TrialResult]) -> tuple[str, Any]:
        alone = self.isolated.pop(future, None)
        try:
            return "ok", future.result()
        except BrokenProcessPool as exc:
            return "died", str(exc) or "the process pool broke"
        except Exception as exc:  # run_trial never raises: this is the pickling of its result
            return "error", f"{type(exc).__name__}: {exc}"
        except (KeyboardInterrupt, Interrupted) as exc:  # the worker's, not ours: it was signalled
            return "interrupted", signal_of(exc)
        finally:
            if alone is not None:
                _shut(alone)

    def cancel(self, futures: list[Any]) -> None:
        for future in futures:
            future.cancel()
        for pool in (self.shared, *self.isolated.values()):
            # The running trials are ended with their processes: nothing else stops them (a
            # runner stops at the end of its tick; close() kills what is left).
            for proc in _processes(pool):
                with contextlib.suppress(Exception):
                    proc.terminate()

    def close(self) -> None:
        for pool in (self.shared, *self.isolated.values()):
            with contextlib.suppress(Exception):
                _shut(pool)
        self.isolated.clear()


def _processes(pool: cf.ProcessPoolExecutor) -> list[Any]:
    return list((getattr(pool, "_processes", None) or {}).values())


def _shut(pool: cf.ProcessPoolExecutor, grace_s: float = EXIT_GRACE_S) -> None:
    """Shut ``pool`` down: nothing queued runs, its workers have ``grace_s`` to exit, then are killed.

    A pool that broke (a worker died) ends the others with SIGTERM and waits for them; a worker
    whose runner takes that SIGTERM as a request to stop at the end of its tick then waits for
    work on a queue whose lock the dead one may hold, and the pool would wait for it forever.
    """
    processes = _processes(pool)
    manager = getattr(pool, "_executor_manager_thread", None)  # it joins the workers
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + grace_s
    while processes and (left_s := deadline - time.monotonic()) > 0:
        ended = multiprocessing.connection.wait([p.sentinel for p in processes], timeout=left_s)
        processes = [p for p in processes if p.sentinel not in ended]
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.kill()
    if manager is not None:
        manager.join()


class ClusterError(RuntimeError):
    """The cluster could not be started or reached; the message says which and why (one line)."""


def quiet_dask_logs(verbose: bool) -> None:
    """Dask's INFO lines (about 30 for a local cluster, among them a hint to install
    jupyter-server-proxy) only with ``-v``; its warnings and errors always."""
    for name in ("distributed", "dask"):
        logging.getLogger(name).setLevel(logging.INFO if verbose else logging.WARNING)


def _probe(address: str, timeout_s: float) -> None:
    """One TCP connection to the scheduler's port, so that a refused or silent port is one line
    within ``timeout_s`` (Dask itself retries a refused connection until its timeout, and waits
    30 s for the handshake of a port that accepts and says nothing). A Dask scheduler speaks
    first on plain TCP; over TLS and websockets the client does, so there only the connection
    is tried."""
    import socket

    scheme, _, rest = address.partition("://")
    host, _, port = rest.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s) as sock:
            if scheme == "tcp" and not sock.recv(1):
                raise ClusterError(f"the server at {address} closed the connection: it is no Dask scheduler")
    except TimeoutError:
        raise ClusterError(f"no Dask scheduler answered at {address} within {timeout_s:g} s") from None
    except OSError as exc:
        raise ClusterError(f"cannot reach a Dask scheduler at {address}: {exc.strerror or exc}") from None


class DaskSession:
    """A Dask client, with the local cluster it runs on for ``local:N``; :meth:`close` ends both.

    Commands open it before they create their output folder (a scheduler that is not there is
    an input error, exit 2, and leaves nothing behind) and hand it to :func:`run_series`.
    """

    def __init__(
        self, cluster: Cluster, *, timeout_s: float = CONNECT_TIMEOUT_S, verbose: bool = False
    ) -> None:
        if not cluster_available():
            raise ClusterError("--cluster needs Dask distributed: pip install -e '.[cluster]'")
        quiet_dask_logs(verbose)
        self.cluster = cluster
        self.local: Any = None
        self.client: Any = None
        if not cluster.local:
            self._connect(str(cluster.address), timeout_s)
            return
        # A signal while the local cluster starts would leave its worker processes behind: it
        # waits until there is something to close.
        with held() as hold:
            self._start_local(cluster.workers, verbose)
        if hold.signum:
            self.close()
            raise Interrupted(hold.signum)

    def _start_local(self, workers: int, verbose: bool) -> None:
        import dask
        from distributed import Client, LocalCluster

        # A worker that dies under a trial makes the scheduler give up on it at once: the
        # one retry is ours (the same rule as the pool's), not the scheduler's three. A
        # worker is handed one trial at a time (saturation 1.0: the rest wait on the
        # scheduler), so that a death is charged to the trial that was running only.
        with dask.config.set(
            {
                "distributed.scheduler.allowed-failures": 0,
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.worker.multiprocessing-method": START_METHOD,
                "distributed.worker.daemon": False,
                # Its sampling profiler walks the stacks every 10 ms and competes with the
                # trial, which holds the GIL, for it.
                "distributed.worker.profile.enabled": False,
                # The event loops' housekeeping wakes every worker 50 times a second by
                # default (tick 20 ms) and samples the system twice a second; trials last
                # about a second each, so once a second is plenty.
                "distributed.admin.tick.interval": "1s",
                "distributed.admin.system-monitor.interval": "5s",
                # The workers get this process's environment, as the pool's do. Dask's
                # default sets MALLOC_TRIM_THRESHOLD_, which turns off glibc's adaptive
                # mmap threshold: every large image array is then mapped and unmapped anew.
                "distributed.nanny.pre-spawn-environ": {},
                # The worker processes log on their own; the same quiet as here.
                "logging.distributed": "info" if verbose else "warning",
            }
        ):
            try:
                self.local = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    # No dashboard; the scheduler's HTTP server (health, metrics) on any free
                    # loopback port: its default 8787 may be another cluster's, and Dask then
                    # warns in four lines that it moved.
                    dashboard_address="127.0.0.1:0",
                    scheduler_kwargs={"dashboard": False},
                    host="127.0.0.1",
                    silence_logs=logging.INFO if verbose else logging.WARNING,
                    memory_limit=0,  # no spilling or pausing: a trial holds a few tens of MB
                )
            except Exception as exc:
                raise ClusterError(f"the local Dask cluster did not start: {exc}") from None
        self.client = Client(self.local)
        # Ctrl-C at the terminal reaches these workers too: it is the client's to handle.
        # (Workers of an existing cluster are left alone: their owner stops them so.)
        with contextlib.suppress(Exception):
            self.client.run(_ignore_sigint)

    def _connect(self, address: str, timeout_s: float) -> None:
        from distributed import Client

        # Up to --cluster-timeout: a signal ends the wait (also where signals are held), and
        # nothing is left behind but a socket.
        with raising():
            _probe(address, timeout_s)  # every scheme taken (_SCHEMES) runs over TCP
            try:
                self.client = Client(address, timeout=timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ClusterError(
                    f"no Dask scheduler answered at {address} within {timeout_s:g} s ({exc})"
                ) from None

    def describe(self) -> str:
        return self.cluster.describe()

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close()
        if self.local is not None:
            with contextlib.suppress(Exception):
                self.local.close()

    def __enter__(self) -> DaskSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Dask(_Backend):
    """A Dask distributed cluster's workers, through an open :class:`DaskSession`."""

    def __init__(self, session: DaskSession, task: Task, *, owned: bool) -> None:
        self.session = session
        self.client = session.client
        self.owned = owned  # opened by run_series for this series: closed with it
        self.task = task
        self._slots = 1
        self._asked_s = -DASK_SLOTS_EVERY_S

    @property
    def capacity(self) -> int:  # type: ignore[override]
        """The worker threads up now: no more trials than that are handed to the scheduler, so
        that none waits on a worker behind another trial (a death there would be charged to it
        too) and a restarted worker is counted only once it is back."""
        now = time.monotonic()
        if now - self._asked_s >= DASK_SLOTS_EVERY_S:
            self._asked_s = now
            with contextlib.suppress(Exception):
                self._slots = max(1, sum(self.client.nthreads().values()))
        return self._slots

    def submit(self, spec: TrialSpec, attempt: int) -> Any:
        return self.client.submit(run_in_worker, self.task, spec, pure=False, retries=0)

    def wait(self, futures: list[Any], timeout_s: float) -> list[Any]:
        from distributed import wait

        try:
            wait(futures, timeout=timeout_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        return [f for f in futures if f.done()]

    def outcome(self, future: Any) -> tuple[str, Any]:
        from distributed import KilledWorker

        try:
            return "ok", future.result()
        except KilledWorker as exc:
            return "died", f"KilledWorker: {exc}"
        except Exception as exc:
            return "error", f"{type(exc).__name__}: {exc}"
        except (KeyboardInterrupt, Interrupted) as exc:  # the worker's: it was signalled
            return "interrupted", signal_of(exc)

    def cancel(self, futures: list[Any]) -> None:
        with contextlib.suppress(Exception):
            self.client.cancel(futures, force=True)

    def close(self) -> None:
        if self.owned:
            self.session.close()


# -- stopping --------------------------------------------------------------------------------------
class _Stop(held):
    """SIGINT/SIGTERM: the first stops scheduling, the second cancels the trials in flight.

    Held for the whole series, also while the workers are shut down, so that no signal cuts the
    shutdown short (which would leave workers behind) or goes unreported.
    """

    def __init__(self) -> None:
        super().__init__()
        self.requested = False
        self.cancel = False

    def _note(self, signum: int, frame: Any = None) -> None:
        if not signum:
            return
        super()._note(signum, frame)
        if self.requested:
            self.cancel = True
            print("\nstopping now: cancelling the trials in flight", file=sys.stderr)
            return
        self.requested = True
        print(
            "\nstopping: no new trials; waiting for the ones in flight (Ctrl-C again cancels them)",
            file=sys.stderr,
        )


# -- the series ------------------------------------------------------------------------------------
def run_series(
    specs: Sequence[TrialSpec],
    *,
    jobs: int = 1,
    on_result: OnResult | None = None,
    mp_context: Any = None,
    cluster: Cluster | DaskSession | None = None,
    task: Task = run_trial,
    poll_s: float = 0.2,
) -> SeriesOutcome:
    """Run ``specs``; ``on_result(spec, result)`` is called as each trial finishes (any order).

    ``jobs``: pool processes (1 and no ``cluster``: in this process); ``cluster``: run on Dask
    instead (``jobs`` is then unused): an open :class:`DaskSession` (left open), or a
    :class:`Cluster` to connect to for this series; ``task``: what runs a spec, a module-level
    function that a worker can import (default :func:`run_trial`); ``mp_context``: the pool's
    multiprocessing context (default :func:`process_context`; tests pass ``fork`` to hand
    patched state on). Results come back in spec order. An exception from ``on_result`` stops
    the series (a KeyboardInterrupt quietly, anything else is raised after the workers are shut
    down).
    """
    if cluster is None and (jobs <= 1 or len(specs) <= 1):
        return _run_here(specs, on_result, task)
    if not specs:
        return SeriesOutcome([], False, pending())
    with _Stop() as stop:
        backend: _Backend
        if isinstance(cluster, DaskSession):
            backend = _Dask(cluster, task, owned=False)
        elif cluster is not None:
            try:
                backend = _Dask(DaskSession(cluster), task, owned=True)
            except Interrupted:  # noted by stop: nothing ran
                return SeriesOutcome([], True, stop.signum)
        else:
            backend = _Pool(min(jobs, len(specs)), task, mp_context or process_context())
        return _drive(backend, specs, on_result, poll_s, stop)


def _signal_of_trial(result: TrialResult) -> int:
    # The runner stops a trial on SIGINT or SIGTERM and says which in its stop reason.
    return int(signal.SIGTERM) if "SIGTERM" in (result.reason or "") else int(signal.SIGINT)


def _run_here(specs: Sequence[TrialSpec], on_result: OnResult | None, task: Task) -> SeriesOutcome:
    """One trial after the other in this process.

    A trial runs ``with raising()``: a signal while it loads or connects stops it there, one
    while it ticks makes the runner stop it at the end of the tick. Between trials and while a
    result is recorded, a signal is held (a row and its count stay together) and stops the series
    before the next trial. Whichever handler took it, the series reports it (:class:`held`).
    """
    results: list[TrialResult] = []
    why = 0  # a stop that no signal to this process explains (a task that raised or said so)
    with held() as hold:
        for spec in specs:
            if hold.signum:
                break
            try:
                with raising():
                    result = task(spec)
            except (KeyboardInterrupt, Interrupted) as exc:
                why = signal_of(exc)
                break
            if result.outcome == "interrupted":
                why = _signal_of_trial(result)
                break
            results.append(result)
            if on_result is not None:
                try:
                    on_result(spec, result)
                except KeyboardInterrupt:
                    why = int(signal.SIGINT)
                    break
    signum = hold.signum or why
    return SeriesOutcome(results, bool(signum) and len(results) < len(specs), signum)


def _drive(
    backend: _Backend, specs: Sequence[TrialSpec], on_result: OnResult | None, poll_s: float, stop: _Stop
) -> SeriesOutcome:
    waiting = deque(range(len(specs)))  # plan order; a retry goes to the front
    deaths: dict[int, int] = {}
    inflight: dict[Any, int] = {}
    by_index: dict[int, TrialResult] = {}
    interrupted = 0  # the signal behind it, once a worker's trial was interrupted

    def keep(i: int, result: TrialResult) -> None:
        by_index[i] = result
        if on_result is not None:
            on_result(specs[i], result)

    def settle(future: Any) -> None:
        nonlocal interrupted
        i = inflight.pop(future)
        kind, value = backend.outcome(future)
        if kind == "ok" and value.outcome == "interrupted":  # its runner was signalled
            kind, value = "interrupted", _signal_of_trial(value)
        if kind == "interrupted":  # a worker was signalled (Ctrl-C at the terminal, the group)
            interrupted = interrupted or value
        elif kind == "ok":
            keep(i, value)
        elif kind == "error":
            keep(i, _broken(specs[i], value))
        else:
            deaths[i] = deaths.get(i, 0) + 1
            # After a signal to the process group a worker's death is no news (nor retried).
            (log.debug if stop.requested else log.warning)(
                "trial %s: its worker died (attempt %d): %s", specs[i].trial_id, deaths[i], value
            )
            if deaths[i] > RETRIES:
                keep(i, _died(specs[i], value, deaths[i]))
            else:
                waiting.appendleft(i)

    try:
        while waiting or inflight:
            if stop.requested or interrupted:
                if stop.cancel or interrupted or not inflight:
                    break
            else:
                while waiting and len(inflight) < backend.capacity:
                    i = waiting.popleft()
                    inflight[backend.submit(specs[i], deaths.get(i, 0))] = i
            for future in backend.wait(list(inflight), poll_s):
                settle(future)
    except KeyboardInterrupt:  # from on_result, or a signal outside the main thread's handler
        interrupted = interrupted or int(signal.SIGINT)
    finally:
        try:
            if inflight:
                backend.cancel(list(inflight))
        finally:
            with contextlib.suppress(KeyboardInterrupt):
                backend.close()
    signum = stop.signum or interrupted
    missing = len(by_index) < len(specs)
    return SeriesOutcome([by_index[i] for i in sorted(by_index)], bool(signum) and missing, signum)
