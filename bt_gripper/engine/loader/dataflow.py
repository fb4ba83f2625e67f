"""The dataflow check: every ``{key}`` and every required skill input is written before it is read.

Walks the loaded tree the way its composites can run it. A key is *sure* at a node when every
way of reaching the node wrote it first (an earlier sibling in a sequence that succeeded, the
``blackboard:`` section, a guard's condition); it *may* be there when only some ways wrote it
(an earlier child of a selector, which runs only after that child failed; a sibling in a
parallel, which is not ordered; a child under ``inverter`` or ``force_success``). Reading a key
that is never written before is an error (with the closest written key as a did-you-mean);
reading one that may be missing is a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import reduce
from typing import NamedTuple

from py_trees import behaviour

from ...errors import Diagnostic
from ...fields import did_you_mean
from ..yamlsrc import Mark


@dataclass(frozen=True)
class DiagnosticWarning(Diagnostic):
    """A located finding that does not fail ``validate``."""

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}: warning: {self.message}"


@dataclass(frozen=True)
class FlowRead:
    """A read of ``key`` by a node: at ``mark``; ``what`` names it in a message."""

    key: str
    mark: Mark
    what: str


@dataclass
class Flow:
    """What one node reads and writes, and how its children run (its spec's ``flow``)."""

    flow: str
    reads: list[FlowRead] = field(default_factory=list)
    writes: set[str] = field(default_factory=set)
    children: list[Flow] = field(default_factory=list)
    all_must_succeed: bool = True  # parallel: success all (True) or one

    def all_writes(self) -> set[str]:
        out = set(self.writes)
        for c in self.children:
            out |= c.all_writes()
        return out


class Built(NamedTuple):
    """A built node and what it reads and writes."""

    node: behaviour.Behaviour
    flow: Flow


def _covered(key: str, keys: frozenset[str]) -> bool:
    """``key`` is written, or a key above it (``a`` covers ``a.b``)."""
    if key in keys:
        return True
    parts = key.split(".")
    return any(".".join(parts[:i]) in keys for i in range(1, len(parts)))


class _Checker:
    def __init__(self, known: set[str]) -> None:
        self.known = sorted(known)
        self.errors: list[Diagnostic] = []
        self.warnings: list[Diagnostic] = []

    def visit(
        self, f: Flow, sure: frozenset[str], maybe: frozenset[str]
    ) -> tuple[frozenset[str], frozenset[str]]:
        """(keys sure after ``f`` succeeded, keys that may be written after ``f`` ran)."""
        for r in f.reads:
            if _covered(r.key, sure):
                continue
            if _covered(r.key, maybe):
                self.warnings.append(
                    DiagnosticWarning(
                        r.mark.file,
                        r.mark.line,
                        r.mark.col,
                        f"{r.what}: blackboard key '{r.key}' is written only in some branches "
                        "before it is read here",
                    )
                )
            else:
                hint = did_you_mean(r.key, [k for k in self.known if k != r.key])
                self.errors.append(
                    r.mark.error(
                        f"{r.what}: blackboard key '{r.key}' is read here, but no node writes it before{hint}"
                    )
                )
        if f.flow == "leaf":
            return sure | f.writes, maybe | f.writes
        if f.flow == "sequence":
            s, m = sure, maybe
            for c in f.children:
                s, m = self.visit(c, s, m)
            return s, m
        if f.flow == "selector":
            m = maybe
            successes = []
            for c in f.children:
                cs, m = self.visit(c, sure, m)
                successes.append(cs)
            return reduce(frozenset.intersection, successes), m
        if f.flow == "parallel":
            everything = [frozenset(c.all_writes()) for c in f.children]
            m = maybe
            successes = []
            for i, c in enumerate(f.children):
                others = frozenset().union(*(w for j, w in enumerate(everything) if j != i))
                cs, cm = self.visit(c, sure, maybe | others)
                successes.append(cs)
                m = m | cm
            join = frozenset.union if f.all_must_succeed else frozenset.intersection
            return reduce(join, successes), m
        # decorators: one child
        cs, cm = sure, maybe
        for c in f.children:
            cs, cm = self.visit(c, cs, cm)
        return (cs if f.flow == "pass" else sure), cm


def check_dataflow(root: Flow, initial: set[str]) -> tuple[list[Diagnostic], list[Diagnostic]]:
    """(errors, warnings) of the tree whose flow is ``root``, with ``initial`` keys set at start."""
    checker = _Checker(root.all_writes() | initial)
    start = frozenset(initial)
    checker.visit(root, start, start)
    key = lambda d: (d.file, d.line, d.col, d.message)  # noqa: E731
    return sorted(set(checker.errors), key=key), sorted(set(checker.warnings), key=key)
