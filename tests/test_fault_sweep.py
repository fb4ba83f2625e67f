"""A sampled subset of the fault sweep (bench/faults.py): every fault kind, every phase of the
singulation tree, both fault forms, in process; and the sweep's checker catches escapes."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import pytest

from drivers.sim.faults import FAULT_KINDS

ROOT = Path(__file__).resolve().parent.parent
TREE = "trees/singulation.yaml"


def _load_bench() -> Any:
    spec = importlib.util.spec_from_file_location("bench_faults", ROOT / "bench" / "faults.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_faults"] = module
    spec.loader.exec_module(module)
    return module


bench = _load_bench()


@pytest.fixture(scope="module")
def phases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, float]:
    """Start time of each top-level step of a clean singulation run (its phases)."""
    record = tmp_path_factory.mktemp("clean") / "record"
    assert bench._quiet_main(["--tree", str(ROOT / TREE), "--record", str(record)]) == 0
    starts: dict[str, float] = {}
    for line in (record / "events.jsonl").read_text().splitlines():
        event = json.loads(line)
        node = str(event.get("node", ""))
        # A phase starts at its first status change (classify finishes in its first tick).
        if event["kind"] == "status" and node.count("/") == 1:
            starts.setdefault(node.split("/")[1], float(event["t"]))
    assert {"home", "approach", "grasp", "lift_holding", "rub", "classify", "place",
            "back_home"} <= set(starts)
    return starts


def _sample(phases: dict[str, float]) -> list[Any]:
    """Each kind in at least two phases, each phase with at least two kinds, 0.2 s into the
    phase; plus the random form once per kind."""
    kinds = sorted(FAULT_KINDS)
    out = []
    for i, start_s in enumerate(sorted(phases.values())):
        for kind in (kinds[i % len(kinds)], kinds[(i + 3) % len(kinds)]):
            out.append(bench.Case(TREE, kind, FAULT_KINDS[kind][0], f"{kind}@{start_s + 0.2:.3f}",
                                  0, 60.0))
    for j, kind in enumerate(kinds):
        out.append(bench.Case(TREE, kind, FAULT_KINDS[kind][0], f"{kind}~2", 11 + j, 60.0))
    return out


def test_sampled_sweep_has_no_escape(phases: dict[str, float]) -> None:
    sample = _sample(phases)
    assert {c.kind for c in sample} == set(FAULT_KINDS)
    bench._init_worker()
    try:
        outcomes = [bench.run_case(case) for case in sample]
    finally:
        import logging

        logging.disable(logging.NOTSET)
    escapes = [(o.case.fault, o.problems) for o in outcomes if o.problems]
    assert escapes == []
    assert sum(o.injected for o in outcomes) >= len(sample) - 2  # ~2/s fires almost surely
    assert all(o.exit_code == 3 for o in outcomes if o.injected)


def _record(tmp_path: Path, events: list[dict[str, Any]], summary: dict[str, Any]) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "events.jsonl").write_text("\n".join(json.dumps(e) for e in events) + "\n")
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    return tmp_path


GOOD = [
    {"t": 1.0, "kind": "fault", "device": "arm", "fault": "arm_protective_stop"},
    {"t": 1.0, "kind": "fault", "device": "arm", "fault": "ProtectiveStopError", "latched": True},
    {"t": 1.0, "kind": "command", "device": "arm", "op": "stop", "safe_stop": True},
    {"t": 1.0, "kind": "safe_stop"},
]
SUMMARY = {"failure": {"device": "arm", "reason": "arm: protective stop"}, "reason": "x"}


@pytest.mark.parametrize(("change", "says"), [
    (lambda ev, s: None, None),
    (lambda ev, s: ev.insert(2, {"t": 1.0, "kind": "command", "device": "gripper",
                                 "op": "move"}), "after the fault"),
    (lambda ev, s: ev.pop(), "no safe stop"),
    (lambda ev, s: s["failure"].update(device="gripper", reason="gripper: x"), "names device"),
    (lambda ev, s: ev.pop(1), "no latched fault"),
])
def test_the_checker_finds_each_kind_of_escape(tmp_path: Path, change: Any, says: str | None) -> None:
    events = [dict(e) for e in GOOD]
    summary = json.loads(json.dumps(SUMMARY))
    change(events, summary)
    case = bench.Case(TREE, "arm_protective_stop", "arm", "arm_protective_stop@1", 0, 60.0)
    outcome = bench.check(case, 3, _record(tmp_path / "r", events, summary))
    if says is None:
        assert outcome.problems == []
    else:
        assert any(says in p for p in outcome.problems), outcome.problems


def test_the_checker_refuses_a_wrong_exit_code_and_a_broken_record(tmp_path: Path) -> None:
    case = bench.Case(TREE, "arm_protective_stop", "arm", "arm_protective_stop@1", 0, 60.0)
    record = _record(tmp_path / "r", GOOD, SUMMARY)
    assert any("exit 1" in p for p in bench.check(case, 1, record).problems)
    with open(record / "events.jsonl", "a") as fh:
        fh.write('{"t": 2.0, "kind": "sta')
    assert any("not JSON" in p for p in bench.check(case, 3, record).problems)


def test_default_trees_cover_the_card_task_once_it_exists() -> None:
    assert TREE in bench.default_trees()
    assert "trees/card_insertion.yaml" in bench.TASK_TREES
