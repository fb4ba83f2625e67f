"""The architecture of ARCHITECTURE.md, checked: the import-linter contracts of pyproject.toml
hold, and the only import cycles between modules of bt_gripper, skills and drivers are the ones
ARCHITECTURE.md explains (at most two). Lazy imports inside functions count, as grimp finds them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import pytest

grimp = pytest.importorskip("grimp", reason="needs import-linter (pip install -e '.[test]')")

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("bt_gripper", "skills", "drivers")
MAX_CYCLES = 2
PENDING: tuple[frozenset[str], ...] = ()


@pytest.fixture(scope="module")
def graph() -> Any:
    """This checkout's import graph (not an installed copy's), lazy imports included."""
    sys.path.insert(0, str(ROOT))
    try:
        built = grimp.build_graph(*PACKAGES, cache_dir=None)
    finally:
        sys.path.remove(str(ROOT))
    return built


def import_cycles(graph: Any) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[frozenset[str]] = []
    for start in sorted(graph.modules):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.find_modules_directly_imported_by(start))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            nxt = next(edges, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph.find_modules_directly_imported_by(nxt)))))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return sorted(found, key=sorted)


def explained_cycles() -> list[frozenset[str]]:
    """The cycles ARCHITECTURE.md's "Allowed import cycles" lists: the modules named in each item."""
    text = (ROOT / "ARCHITECTURE.md").read_text(encoding="utf-8")
    section = text.split("### Allowed import cycles", 1)[1].split("\n#", 1)[0]
    items = re.split(r"\n- ", "\n" + section.strip())
    named = [frozenset(re.findall(r"`((?:bt_gripper|skills|drivers)(?:\.\w+)*)`", item)) for item in items]
    return [cycle for cycle in named if cycle]


def shown(cycles: list[frozenset[str]]) -> str:
    return "; ".join(" <-> ".join(sorted(c)) for c in cycles) or "none"


def test_the_cycle_finder_finds_a_cycle_through_a_lazy_import() -> None:
    g = grimp.ImportGraph()
    for module in ("p", "p.a", "p.b", "p.c", "p.d"):
        g.add_module(module)
    g.add_import(importer="p.a", imported="p.b")
    g.add_import(importer="p.b", imported="p.c")
    g.add_import(importer="p.c", imported="p.a")  # e.g. inside a function
    g.add_import(importer="p.c", imported="p.d")
    assert import_cycles(g) == [frozenset({"p.a", "p.b", "p.c"})]


def test_the_layer_contracts_hold() -> None:
    pytest.importorskip("importlinter.cli", reason="needs import-linter (pip install -e '.[test]')")
    # In a child process: import-linter configures logging with dictConfig, which disables every
    # logger that exists by then, and the rest of this worker's tests read their warnings.
    run = ("import sys; from importlinter.cli import lint_imports; "
           f"sys.exit(lint_imports(config_filename={str(ROOT / 'pyproject.toml')!r}, no_cache=True))")
    done = subprocess.run([sys.executable, "-c", run], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stdout + done.stderr


def test_no_import_cycle_but_those_explained_or_being_removed(graph: Any) -> None:
    cycles = import_cycles(graph)
    unexplained = [c for c in cycles if c not in explained_cycles() and c not in PENDING]
    assert not unexplained, f"import cycles ARCHITECTURE.md does not explain: {shown(unexplained)}"


@pytest.mark.xfail(bool(PENDING), strict=False,
                   reason="issue 21: parts A and C remove the pending cycles; hard once merged")
def test_at_most_two_import_cycles_each_explained_in_architecture_md(graph: Any) -> None:
    cycles = import_cycles(graph)
    warnings.warn(f"{len(cycles)} import cycle(s): {shown(cycles)}", stacklevel=1)
    explained = explained_cycles()
    assert len(cycles) <= MAX_CYCLES, f"{len(cycles)} import cycles, at most {MAX_CYCLES}: {shown(cycles)}"
    assert sorted(cycles, key=sorted) == sorted(explained, key=sorted), (
        f"found: {shown(cycles)}; ARCHITECTURE.md explains: {shown(explained)}"
    )
