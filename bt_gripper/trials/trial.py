"""One trial: load the config and the tree for its seed and object, run it, say what happened.

A trial counts as a success for Table I when the object **stayed held through the rub**
(the paper: "the object remaining stable during the singulation process"):

- if the tree has a ``rub`` skill, when a rub node that started reported all the cycles it
  was asked for: its ``rub.cycles_done`` output (under its possibly renamed key) reached its
  ``cycles`` parameter. The rub fails as soon as the contact vanishes (a drop or a
  squeeze-out), so reaching the count means the object was held through every stroke; what
  the tree does afterwards (classify, place) does not change it;
- if the tree has no ``rub`` skill (test trees, other tasks), when the tree succeeded; for the
  card insertion (a tree with card skills) that means the card went into the reader.

Every trial also notes the tree time of each phase (each child of the root, by its name) and,
for the card, the pushes each ``explore_push`` made per axis and the side the card showed.
"""

from __future__ import annotations

import copy
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..engine.records import jsonable
from .plan import TrialSpec

log = logging.getLogger(__name__)

#: Outcomes that are not a finished trial: left out of every count (``infrastructure``: the
#: worker process died on every attempt, see trials.executor).
NOT_RUN = ("interrupted", "skipped", "infrastructure")


@dataclass
class TrialResult:
    """What one trial did (one line of ``trials.jsonl``)."""

    tree: str
    object: str
    index: int
    seed: int
    outcome: str  # success | failure | device_fault | max_seconds | stopped | interrupted | error | skipped
    held: bool  # the Table I success: held through the rub (module docstring)
    reason: str | None = None  # the failure report's one line (node [skill]: cause)
    cause: str | None = None  # the failing node's own words, without the node
    node: str | None = None
    skill: str | None = None
    device: str | None = None
    failure_time_s: float | None = None
    tree_time_s: float = 0.0
    wall_time_s: float = 0.0  # the whole trial: config, tree, connect, run, close
    ticks: int = 0
    label: str | None = None
    confidence: float | None = None
    rub_cycles_done: int | None = None
    rub_cycles_requested: int | None = None
    operator: dict[str, Any] | None = None  # the operator's answers (real backend)
    phases_s: dict[str, float] | None = None  # tree time of each child of the root that ran
    explore_steps: dict[str, int] | None = None  # pushes per exploration axis (card insertion)
    card_side: str | None = None  # the face detect_card_side first saw (card insertion)

    @property
    def counted(self) -> bool:
        """Whether the trial finished and enters the tables."""
        return self.outcome not in NOT_RUN

    @property
    def trial_id(self) -> str:
        return f"{self.tree}/{self.object}/{self.index:03d}"

    def to_json(self) -> dict[str, Any]:
        return jsonable(asdict(self))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrialResult:
        return cls(**data)


def _skill_nodes(tree: Any, skill: str) -> list[Any]:
    return [n for n in tree.iter_nodes() if getattr(getattr(n, "MANIFEST", None), "name", None) == skill]


def _output_key(node: Any, port: str, default: str) -> str:
    try:
        return str(node.output_key(port))
    except (AttributeError, KeyError):
        return default


def rub_progress(tree: Any, blackboard: dict[str, Any]) -> tuple[int | None, int | None] | None:
    """(cycles done, cycles requested) of the tree's rub, or None if it has no ``rub`` skill.

    Of several rub nodes, the one that came closest to its count; a rub that never started
    gives (None, None).
    """
    nodes = _skill_nodes(tree, "rub")
    if not nodes:
        return None
    best: tuple[int | None, int | None] = (None, None)
    for node in nodes:
        requested = (getattr(node, "params", None) or {}).get("cycles")
        if requested is None:  # params are resolved when the node starts
            continue
        done = blackboard.get(_output_key(node, "cycles_done", "rub.cycles_done"))
        done_n = int(done) if isinstance(done, (int, float)) and not isinstance(done, bool) else 0
        if best[1] is None or done_n - int(requested) > (best[0] or 0) - best[1]:
            best = (done_n, int(requested))
    return best


def held_through_rub(tree: Any, blackboard: dict[str, Any], succeeded: bool) -> bool:
    """The Table I success of a finished run (module docstring)."""
    progress = rub_progress(tree, blackboard)
    if progress is None:
        return succeeded
    done, requested = progress
    return done is not None and requested is not None and done >= requested


def phase_times(tree: Any, events: list[dict[str, Any]]) -> dict[str, float]:
    """Tree time from start to end of each child of the root (by its path below the root), in
    the order they ran; a phase still running at the end counts until the last event."""
    root = tree.root
    prefix = f"{root.name}/"
    children = {f"{prefix}{c.name}": c.name for c in getattr(root, "children", [])}
    start: dict[str, float] = {}
    out: dict[str, float] = {}
    last_t = 0.0
    for e in events:
        last_t = max(last_t, float(e.get("t", 0.0)))
        if e.get("kind") != "status" or e.get("node") not in children:
            continue
        name = children[e["node"]]
        if e["new"] == "RUNNING" and name not in start:
            start[name] = float(e["t"])
        elif e["new"] in ("SUCCESS", "FAILURE"):
            begun = start.get(name, float(e["t"]))
            out[name] = round(float(e["t"]) - begun, 3)
    for name, begun in start.items():
        out.setdefault(name, round(last_t - begun, 3))
    return out


def exploration_steps(tree: Any) -> dict[str, int] | None:
    """Pushes made per axis by the tree's ``explore_push`` nodes that ran (None without any such
    node; empty when none ran)."""
    nodes = _skill_nodes(tree, "explore_push")
    if not nodes:
        return None
    out: dict[str, int] = {}
    for node in nodes:
        axis = (getattr(node, "params", None) or {}).get("axis")
        if axis is not None and hasattr(node, "pushes"):
            out[str(axis)] = out.get(str(axis), 0) + int(getattr(node, "pushes", 0))
    return out


def _card_side(tree: Any, blackboard: dict[str, Any]) -> str | None:
    nodes = _skill_nodes(tree, "detect_card_side")
    if not nodes:
        return None
    if any(hasattr(node, "phase") for node in _skill_nodes(tree, "flip")):
        return "back"  # a flip started: the back faced the sensor first
    side = blackboard.get(_output_key(nodes[0], "side", "card.side"))
    return None if side is None else str(side)


def _classification(tree: Any, blackboard: dict[str, Any]) -> tuple[str | None, float | None]:
    nodes = _skill_nodes(tree, "classify")
    label_key = _output_key(nodes[0], "label", "classification.label") if nodes else "classification.label"
    conf_key = (
        _output_key(nodes[0], "confidence", "classification.confidence")
        if nodes
        else "classification.confidence"
    )
    label = blackboard.get(label_key)
    confidence = blackboard.get(conf_key)
    numeric = isinstance(confidence, (int, float)) and not isinstance(confidence, bool)
    return (None if label is None else str(label), float(confidence) if numeric else None)


def run_trial(spec: TrialSpec, *, clock: Any = None) -> TrialResult:
    """Run one trial in this process; never raises (a broken trial is outcome ``error``).

    ``clock``: the tree clock (default: a :class:`VirtualClock`, or a :class:`WallClock`
    when ``spec.wall_clock``).
    """
    t0 = time.perf_counter()
    base = {"tree": spec.tree_name, "object": spec.object_name, "index": spec.index, "seed": spec.seed}
    try:
        result = _run(spec, clock)
    except KeyboardInterrupt:
        result = TrialResult(**base, outcome="interrupted", held=False, reason="interrupted")
    except Exception as exc:
        log.debug("trial %s broke", spec.trial_id, exc_info=True)
        result = TrialResult(**base, outcome="error", held=False, reason=_describe(exc))
    result.wall_time_s = round(time.perf_counter() - t0, 4)
    return result


def _describe(exc: BaseException) -> str:
    from ..errors import InputError

    if isinstance(exc, InputError):  # located diagnostics, one per line
        return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return f"{type(exc).__name__}: {exc}"


_BASE_CONFIGS: dict[tuple[Any, ...], Any] = {}


def _files_key(paths: tuple[str, ...]) -> tuple[Any, ...]:
    """Which files, and which version of each (a relative name means another file elsewhere)."""
    out = []
    for p in paths:
        path = Path(p).resolve()
        out.append((str(path), path.stat().st_mtime_ns if path.is_file() else None))
    return tuple(out)


def trial_config(spec: TrialSpec) -> Any:
    """The trial's :class:`Config`: the files and ``--set`` values, then the trial's overrides.

    The same as ``load_config(paths, sets, overrides)``, but the files are parsed once per
    process (a series reads the same files for every trial) and only the overrides and the
    validation are redone per trial.
    """
    from ..compose import load_config
    from ..engine.config import Config, validate_config
    from ..engine.yamlsrc import Mark
    from ..errors import InputError

    key = (_files_key(spec.config_paths), spec.sets)
    base = _BASE_CONFIGS.get(key)
    if base is None:
        base = _BASE_CONFIGS[key] = load_config(list(spec.config_paths) or None, list(spec.sets))
    cfg = Config(copy.deepcopy(base.data), dict(base.marks), list(base.files))
    for dotted, value in spec.config_overrides().items():
        *parents, last = dotted.split(".")
        node = cfg.data
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = copy.deepcopy(value)
        cfg.marks[dotted] = Mark(f"--{dotted.replace('_', '-')}", 1, 1)
    errors = validate_config(cfg)
    if errors:
        raise InputError(errors)
    return cfg


def _run(spec: TrialSpec, clock: Any) -> TrialResult:
    from .. import app
    from ..compose import tree_loader
    from ..engine.clock import VirtualClock, WallClock
    from ..engine.records import Recorder

    cfg = trial_config(spec)
    tree = tree_loader(cfg.data, settings=cfg.settings).load(spec.tree)
    record = spec.record_path()
    recorder = Recorder(
        Path(record) if record and spec.record_mode == "all" else None,
        keep_in_memory=bool(record) and spec.record_mode == "failed",  # written if it failed
    )
    if recorder.run_dir is not None:
        recorder.write_text("tree.yaml", tree.resolved_text())
        recorder.write_yaml("config.yaml", cfg.data)
    if clock is None:
        clock = WallClock() if spec.wall_clock else VirtualClock()
    try:
        done = app.execute(tree, cfg, clock=clock, recorder=recorder, max_seconds=spec.max_seconds)
    finally:
        recorder.close()
    r = done.result
    snapshot = done.runner.blackboard.snapshot() if done.runner is not None else {}
    progress = rub_progress(tree, snapshot) or (None, None)
    label, confidence = _classification(tree, snapshot)
    failure = r.failure
    reason = failure.one_line() if failure else None
    if reason is None and not r.succeeded and done.runner is not None:
        reason = done.runner.stop_reason
    result = TrialResult(
        tree=spec.tree_name,
        object=spec.object_name,
        index=spec.index,
        seed=spec.seed,
        outcome=r.outcome,
        held=r.outcome != "interrupted" and held_through_rub(tree, snapshot, r.succeeded),
        reason=reason,
        cause=failure.reason if failure else reason,
        node=failure.node if failure else None,
        skill=failure.skill if failure else None,
        device=failure.device if failure else None,
        failure_time_s=failure.time_s if failure else None,
        tree_time_s=float(r.tree_time_s),
        ticks=r.ticks,
        label=label,
        confidence=confidence,
        rub_cycles_done=progress[0],
        rub_cycles_requested=progress[1],
        phases_s=phase_times(tree, recorder.events),
        explore_steps=exploration_steps(tree),
        card_side=_card_side(tree, snapshot),
    )
    if record and spec.record_mode == "failed" and not result.held:
        _write_record(Path(record), tree, cfg.data, recorder, done)
    return result


def _write_record(path: Path, tree: Any, config: dict[str, Any], recorder: Any, done: Any) -> None:
    """The run record of a trial that was kept in memory (``--record failed``)."""
    from ..engine.records import Recorder

    out = Recorder(path)
    try:
        out.write_text("tree.yaml", tree.resolved_text())
        out.write_yaml("config.yaml", config)
        if done.runner is not None:
            out.write_json("summary.json", done.runner.summary())
    finally:
        out.close()
    with open(path / "events.jsonl", "w", encoding="utf-8") as fh:
        for event in recorder.events:
            fh.write(json.dumps(jsonable(event), separators=(",", ":")) + "\n")
