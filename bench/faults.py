"""Fault sweep: every fault kind of the simulated cell, at many moments of every task tree.

    python bench/faults.py [TREE ...] [--positions 50] [--random 22] [--jobs 2] [--seed 0]
                           [--kind KIND ...] [--emulated]

For each tree (default: the shipped task trees that exist, ``trees/singulation.yaml`` and,
once it lands, ``trees/card_insertion.yaml``) a clean run gives the tree's duration; then each
fault kind of :data:`drivers.sim.faults.FAULT_KINDS` is injected

- at ``--positions`` tick positions spread evenly over that duration (``KIND@SECONDS``), and
- in ``--random`` runs at random (``KIND~RATE`` per second, with varying rates and seeds),

each run in a worker process (``--jobs``), in-process through ``bt_gripper.cli.main`` with a
run record. A run *escapes* unless it

1. exits 3 (device fault);
2. names the faulty device in the failure report (``summary.json``: ``failure.device``);
3. calls the safe stop (a ``safe_stop`` event);
4. sends no device command after the fault except the safe stop's (``events.jsonl``: no
   ``command`` without ``"safe_stop": true`` after the latched ``fault`` event; for faults
   that show at once (:data:`IMMEDIATE`), none to the faulty device after the injection);
5. leaves a valid ``events.jsonl`` (every line JSON) and ``summary.json``.

With ``--emulated`` every run (the clean ones too) uses configs/emulated.yaml: the real drivers
and the real ur_rtde against the emulators on loopback, the faults injected into the world they
share and reaching the drivers on the wire. Those runs take at least their tree time (the
emulated cell is paced to the wall clock): start with small ``--positions`` / ``--random``.

A random-rate run whose fault never fired before the tree ended is counted as "not injected"
(not an escape; it says nothing). Prints counts per kind, the detection delay (tree time from
injection to the latched fault), every escape, and exits 1 if there is any.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import multiprocessing
import shutil
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

TASK_TREES = ("trees/singulation.yaml", "trees/card_insertion.yaml")
EMULATED_CONFIG = ROOT / "configs" / "emulated.yaml"
RANDOM_RATES = (0.1, 0.25, 0.5, 1.0, 2.0)
# Faults every later call on the device shows at once: found on the tick they start, so the
# faulty device gets no command at all after them. (A silent gripper or a camera fault shows
# only after its staleness limit or frame periods.)
IMMEDIATE = frozenset({"arm_protective_stop", "gripper_link_drop", "finger_serial_timeout"})
# On the emulated cell a silent Maestro shows only when a reply is due: the driver's writes get
# no acknowledgement, its next poll or read times out after io_timeout_s (0.2 s), and until then
# the targets a rub sends reach the silent board. (The controller's protective stop and a dropped
# TCP link still show at once.) Rule 4's "no command after the latched fault" holds for all.
EMULATED_IMMEDIATE = IMMEDIATE - {"finger_serial_timeout"}


@dataclass(frozen=True)
class Case:
    """One run of the sweep."""

    tree: str
    kind: str
    device: str
    fault: str  # the --fault argument
    seed: int
    max_seconds: float
    config: tuple[str, ...] = ()  # --config arguments of the run (the emulated cell's)


@dataclass
class Outcome:
    """What one run showed."""

    case: Case
    exit_code: int
    problems: list[str] = field(default_factory=list)
    injected: bool = True
    delay_s: float | None = None
    wall_s: float = 0.0


def default_trees() -> list[str]:
    """The shipped task trees present in this checkout."""
    return [t for t in TASK_TREES if (ROOT / t).is_file()]


def _quiet_main(argv: list[str]) -> int:
    from bt_gripper.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return int(main(argv))


def duration_s(tree: str, seed: int, config: tuple[str, ...] = ()) -> float:
    """Tree time of a clean run (the positions are spread over it)."""
    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / "record"
        code = _quiet_main(["--tree", str(ROOT / tree), "--record", str(record), "--seed",
                            str(seed), "--max-seconds", "300", *config])
        summary = json.loads((record / "summary.json").read_text())
    if code != 0:
        raise SystemExit(f"bench/faults.py: the clean run of {tree} did not succeed "
                         f"(exit {code}: {summary.get('reason')})")
    return float(summary["tree_time_s"])


def cases(trees: list[str], positions: int, random_runs: int, seed: int,
          config: tuple[str, ...] = (), kinds: list[str] | None = None) -> list[Case]:
    """Every run of the sweep: positions spread over each tree, plus random-rate runs."""
    from drivers.sim.faults import FAULT_KINDS

    out: list[Case] = []
    for tree in trees:
        length_s = duration_s(tree, seed, config)
        limit_s = length_s + 30.0
        for kind, (device, _) in FAULT_KINDS.items():
            if kinds and kind not in kinds:
                continue
            for i in range(positions):
                at_s = round(length_s * i / positions, 3)  # from the first tick to the last
                out.append(Case(tree, kind, device, f"{kind}@{at_s:g}", seed, limit_s, config))
            for j in range(random_runs):
                rate = RANDOM_RATES[j % len(RANDOM_RATES)]
                out.append(Case(tree, kind, device, f"{kind}~{rate:g}", seed + 1 + j, limit_s,
                                config))
    return out


def _read_events(path: Path) -> tuple[list[dict[str, Any]], str | None]:
    events: list[dict[str, Any]] = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError as exc:
            return events, f"events.jsonl line {number} is not JSON: {exc}"
    return events, None


def check(case: Case, code: int, record: Path) -> Outcome:
    """The run's record against the five rules (see the module docstring)."""
    outcome = Outcome(case, code)
    problems = outcome.problems
    try:
        events, bad = _read_events(record / "events.jsonl")
    except OSError as exc:
        problems.append(f"no events.jsonl: {exc}")
        return outcome
    if bad:
        problems.append(bad)
    try:
        summary = json.loads((record / "summary.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        problems.append(f"summary.json missing or invalid: {exc}")
        summary = {}
    injected = [i for i, e in enumerate(events)
                if e.get("kind") == "fault" and e.get("fault") == case.kind]
    if not injected:
        if "~" in case.fault:
            outcome.injected = False  # the random fault never fired: nothing to judge
            return outcome
        problems.append("no injected fault event in the record")
        return outcome
    first = injected[0]
    if code != 3:
        problems.append(f"exit {code}, not 3 ({summary.get('reason')})")
    failure = summary.get("failure") or {}
    named = failure.get("device") == case.device or f"{case.device}:" in str(failure.get("reason"))
    if not named:
        problems.append(f"failure report names device {failure.get('device')!r}, not "
                        f"{case.device!r} ({summary.get('reason')})")
    if not any(e.get("kind") == "safe_stop" for e in events):
        problems.append("no safe stop")
    latched = next((i for i, e in enumerate(events)
                    if e.get("kind") == "fault" and e.get("latched")), None)
    if latched is None:
        problems.append("no latched fault event")
    else:
        outcome.delay_s = float(events[latched]["t"]) - float(events[first]["t"])
        late = [e for e in events[latched:] if e.get("kind") == "command"
                and not e.get("safe_stop")]
        if late:
            problems.append(f"{len(late)} device command(s) after the fault, e.g. {late[0]}")
    on_faulty = [e for e in events[first:] if e.get("kind") == "command"
                 and e.get("device") == case.device and not e.get("safe_stop")
                 and float(e.get("t", 0.0)) > float(events[first]["t"])]
    immediate = EMULATED_IMMEDIATE if case.config else IMMEDIATE
    if on_faulty and case.kind in immediate:
        problems.append(f"{len(on_faulty)} command(s) to the stopped {case.device}")
    return outcome


def run_case(case: Case) -> Outcome:
    """Runs one case in this process and checks its record."""
    tmp = Path(tempfile.mkdtemp(prefix="bt-faults-"))
    try:
        record = tmp / "record"
        start = time.perf_counter()
        try:
            code = _quiet_main(["--tree", str(ROOT / case.tree), "--record", str(record),
                                "--fault", case.fault, "--seed", str(case.seed),
                                "--max-seconds", f"{case.max_seconds:g}", *case.config])
        except BaseException as exc:  # an escape of any kind is a finding, not a crash
            outcome = Outcome(case, -1, [f"raised {type(exc).__name__}: {exc}"])
            return outcome
        outcome = check(case, code, record)
        outcome.wall_s = time.perf_counter() - start
        return outcome
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _init_worker() -> None:
    import logging

    logging.disable(logging.CRITICAL)  # a sweep provokes faults: their warnings are expected


def sweep(all_cases: list[Case], jobs: int) -> list[Outcome]:
    """Runs every case, ``jobs`` at a time (1: in this process)."""
    if jobs <= 1:
        _init_worker()
        return [run_case(c) for c in all_cases]
    ctx = multiprocessing.get_context("spawn")
    outcomes: list[Outcome] = []
    with ctx.Pool(jobs, initializer=_init_worker, maxtasksperchild=100) as pool:
        for outcome in pool.imap_unordered(run_case, all_cases, chunksize=4):
            outcomes.append(outcome)
            if len(outcomes) % 50 == 0:
                escapes = sum(bool(o.problems) for o in outcomes)
                print(f"  {len(outcomes)}/{len(all_cases)} runs, {escapes} escapes so far",
                      file=sys.stderr, flush=True)
    return outcomes


def report(outcomes: list[Outcome]) -> int:
    """Prints counts per tree and kind, detection delays and every escape; returns escapes."""
    by_kind: dict[tuple[str, str], list[Outcome]] = defaultdict(list)
    for o in outcomes:
        by_kind[(o.case.tree, o.case.kind)].append(o)
    escapes = [o for o in outcomes if o.problems]
    print(f"{'tree':28s} {'kind':24s} {'runs':>5s} {'@':>4s} {'~':>4s} {'exit 3':>6s} "
          f"{'not inj.':>8s} {'escapes':>7s} {'delay median/max s':>19s}")
    for (tree, kind), items in sorted(by_kind.items()):
        forms = Counter("@" if "@" in o.case.fault else "~" for o in items)
        delays = sorted(o.delay_s for o in items if o.delay_s is not None)
        median = delays[len(delays) // 2] if delays else float("nan")
        worst = delays[-1] if delays else float("nan")
        print(f"{Path(tree).stem:28s} {kind:24s} {len(items):5d} {forms['@']:4d} {forms['~']:4d} "
              f"{sum(o.exit_code == 3 for o in items):6d} "
              f"{sum(not o.injected for o in items):8d} "
              f"{sum(bool(o.problems) for o in items):7d} {median:9.3f} / {worst:7.3f}")
    total = len(outcomes)
    judged = sum(o.injected for o in outcomes)
    print(f"\n{total} runs ({judged} with the fault injected), {len(escapes)} escapes")
    for o in escapes:
        print(f"ESCAPE {o.case.tree} --fault {o.case.fault} --seed {o.case.seed}: "
              + "; ".join(o.problems))
    return len(escapes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trees", nargs="*", help="tree files (default: the shipped task trees)")
    parser.add_argument("--positions", type=int, default=50,
                        help="@ tick positions per kind and tree (default 50)")
    parser.add_argument("--random", type=int, default=22,
                        help="~ random-rate runs per kind and tree (default 22)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated cell")
    parser.add_argument("--emulated", action="store_true",
                        help="run on the emulated cell (configs/emulated.yaml): the real drivers "
                             "and ur_rtde against emulators on loopback")
    from drivers.sim.faults import FAULT_KINDS

    parser.add_argument("--kind", action="append", default=None, choices=sorted(FAULT_KINDS),
                        metavar="KIND", help="only this fault kind (repeatable; default: every "
                                             "kind)")
    args = parser.parse_args(argv)
    trees = args.trees or default_trees()
    config = ("--config", str(EMULATED_CONFIG)) if args.emulated else ()
    start = time.perf_counter()
    all_cases = cases(trees, args.positions, args.random, args.seed, config, args.kind)
    print(f"bench/faults.py: {len(all_cases)} runs over {', '.join(trees)} "
          f"({args.jobs} processes{', emulated cell' if args.emulated else ''})")
    outcomes = sweep(all_cases, args.jobs)
    escapes = report(outcomes)
    print(f"wall time {time.perf_counter() - start:.0f} s")
    return 1 if escapes else 0


if __name__ == "__main__":
    raise SystemExit(main())
