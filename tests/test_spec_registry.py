"""Skills come from the ``bt_gripper.skills`` entry-point group: any distribution can add some."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import py_trees
import pytest

from bt_gripper.engine.harness import DryRun
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import ENTRY_POINT_GROUP, Registry, builtin_registry, discover_registry
from bt_gripper.engine.spec import Field, Manifest
from bt_gripper.errors import InputError

ROOT = Path(__file__).resolve().parent.parent

LAB_SKILL = '''
from py_trees import common

from bt_gripper.engine.spec import Field, Manifest, Port
from bt_gripper.engine.skill import Skill


class Wave(Skill):
    """Succeeds at once and writes how often it waved."""

    MANIFEST = Manifest(
        "lab_wave",
        "waves, as a lab's own skill",
        params={"times": Field("integer", "waves", default=2, minimum=1, maximum=5)},
        outputs={"count": Port("lab.waves", "waves done")},
    )

    def on_running(self):
        self.write("count", self.params["times"])
        return common.Status.SUCCESS


def skill_classes():
    return [Wave]
'''


def make_dist(folder: Path, name: str, module: str, body: str, entry: str) -> None:
    """An installed distribution as importlib.metadata sees one: a package and its dist-info."""
    (folder / module).mkdir(parents=True)
    (folder / module / "__init__.py").write_text(textwrap.dedent(body), encoding="utf-8")
    info = folder / f"{name}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n", encoding="utf-8")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{entry}\n", encoding="utf-8")


@pytest.fixture
def lab_dist(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    make_dist(tmp_path, "lab_skills", "lab_skills", LAB_SKILL, "lab = lab_skills:skill_classes")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("lab_skills", None)


def test_the_shipped_skills_come_from_the_entry_point() -> None:
    names = builtin_registry().names()
    assert {"capture_reference", "mpc_grasp", "rub", "classify", "home"} <= set(names)


def test_a_skill_of_a_second_distribution_is_found_and_loads_in_a_tree(lab_dist: Path) -> None:
    registry = discover_registry()
    assert "lab_wave" in registry and "mpc_grasp" in registry
    assert registry.skill("lab_wave") is not None
    tree = TreeLoader(registry, {}, search_path=[]).load_text(
        "name: t\nroot:\n  sequence:\n    - {skill: lab_wave, with: {times: 3}}\n"
        "    - {set: {key: a, value: '{lab.waves}'}}\n"
    )
    assert [n.name for n in tree.iter_nodes()] == ["sequence", "lab_wave", "set"]
    assert not tree.dataflow_errors


def test_two_distributions_naming_the_same_skill_is_an_error(lab_dist: Path) -> None:
    make_dist(lab_dist, "lab_copy", "lab_copy", LAB_SKILL, "copy = lab_copy:skill_classes")
    pattern = r"'lab_wave' is already registered by lab_.*Wave.*entry point '(copy|lab) = "
    with pytest.raises(ValueError, match=pattern):
        discover_registry()
    sys.modules.pop("lab_copy", None)


def test_the_engine_imports_no_skill_or_domain_package() -> None:
    engine = ROOT / "bt_gripper" / "engine"
    domain = ("trials", "commands", "classify", "control", "perception", "monitor", "sweep", "app", "cli")
    forbidden = ("skills", "drivers", *(f"bt_gripper.{d}" for d in domain), *(f"..{d}" for d in domain))
    offenders = []
    for path in engine.rglob("*.py"):
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            words = line.split()
            if words[:1] in (["import"], ["from"]) and len(words) > 1:
                target = words[1]
                if any(target == f or target.startswith(f + ".") for f in forbidden):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert offenders == []


def test_validate_in_a_fresh_interpreter_does_not_import_skills_by_name() -> None:
    code = (
        "import sys; import bt_gripper.engine.loader, bt_gripper.engine.registry, bt_gripper.engine.schema;"
        "print('skills' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"


class Counter(py_trees.behaviour.Behaviour):
    """A py_trees behaviour as py_trees' docs teach it: RUNNING for ``ticks`` ticks, then SUCCESS."""

    def __init__(self, name: str, ticks: int = 2) -> None:
        super().__init__(name)
        self.ticks = ticks
        self.count = 0

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> py_trees.common.Status:
        self.count += 1
        if self.count >= self.ticks:
            return py_trees.common.Status.SUCCESS
        return py_trees.common.Status.RUNNING


COUNTER = Manifest(
    "counter",
    "a plain py_trees behaviour",
    params={"ticks": Field("integer", "ticks until SUCCESS", default=2, minimum=1)},
)
WRAPPERS = {
    "sequence": "sequence: [{skill: counter, with: {ticks: 3}}]",
    "reactive_sequence": "reactive_sequence: [{skill: counter, with: {ticks: 3}}]",
    "selector": "selector: [{skill: counter, with: {ticks: 3}}]",
    "reactive_selector": "reactive_selector: [{skill: counter, with: {ticks: 3}}]",
    "parallel": "parallel: [{skill: counter, with: {ticks: 3}}, {skill: counter, name: other}]",
    "retry": "retry: {attempts: 2, child: {skill: counter, with: {ticks: 3}}}",
    "repeat": "repeat: {times: 2, child: {skill: counter, with: {ticks: 3}}}",
    "timeout": "timeout: {seconds: 5, child: {skill: counter, with: {ticks: 3}}}",
    "delay": "delay: {seconds: 0, child: {skill: counter, with: {ticks: 3}}}",
    "inverter": "inverter: {inverter: {skill: counter, with: {ticks: 3}}}",
    "force_success": "force_success: {skill: counter, with: {ticks: 3}}",
    "force_failure": "inverter: {force_failure: {skill: counter, with: {ticks: 3}}}",
    "oneshot": "oneshot: {skill: counter, with: {ticks: 3}}",
    "guard": "guard: {condition: {skill: counter, name: cond, with: {ticks: 1}}, child: {skill: counter}}",
}


@pytest.mark.parametrize("kind", list(WRAPPERS))
def test_a_plain_py_trees_behaviour_registered_as_a_skill_runs_in_every_composite_and_decorator(
    kind: str,
) -> None:
    registry = Registry()
    registry.register(Counter, COUNTER)
    tree = TreeLoader(registry, {}, search_path=[]).load_text(f"name: t\nroot:\n  {WRAPPERS[kind]}\n")
    counters = [n for n in tree.iter_nodes() if isinstance(n, Counter)]
    assert counters and all(c.ticks in (1, 2, 3) for c in counters)
    assert {c.ticks for c in counters if c.name == "counter"} <= {2, 3}
    result = DryRun(tree, config={}).run(max_ticks=50)
    assert result.outcome == "success", result.failure


def test_a_plain_behaviour_takes_no_blackboard_references() -> None:
    registry = Registry()
    registry.register(Counter, COUNTER)
    with pytest.raises(InputError, match="counter: a plain py_trees behaviour takes its parameters at load"):
        TreeLoader(registry, {}, search_path=[]).load_text(
            "name: t\nblackboard: {n: 2}\nroot: {skill: counter, with: {ticks: '{n}'}}\n"
        )
