"""BehaviorTree.CPP v4 itself reads what ``show --format btcpp`` writes (through behaviortreepy).

Every shipped tree, a tree of every node kind and trees generated as in the round-trip test are
exported; BT.CPP's own parser then creates each tree (``createTreeFromFile``), with a stub node
registered for each entry of the exported ``<TreeNodesModel>`` by its category, so that BT.CPP
checks the XML, every node ID (an ID the model does not list is "Node not recognized"), the
children of every node by its registered category, the ports of its own built-ins and their
values (``msec``, ``num_attempts``, ...), the SubTrees, their ports and the includes.

The bindings can register nodes without ports only (``register_simple_action`` and the like)
and no control nodes, so each stubbed copy handed to BT.CPP has two changes, made after this
test checked them as BT.CPP would: every port of a modelled node is declared in its model
(BT.CPP refuses any other), then removed; a modelled control node (``Guard``) is a
``Sequence`` there.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import behaviortreepy as btcpp
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from test_btcpp_roundtrip import CONFIG, REGISTRY, trees

from bt_gripper.btcpp import export_tree
from bt_gripper.engine.loader import TreeLoader

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "trees").glob("*.yaml"))
SUCCESS = btcpp.NodeStatus.SUCCESS

EVERY_KIND = """\
name: every_kind
params: {n: 2}
blackboard: {a.b: 1, k.x: 3}
subtrees:
  probe:
    params: {n: 1}
    root: {set: {key: p.out, value: $params.n}}
root:
  sequence:
    - reactive_sequence: [{check: {key: a.b, equals: 1}}, {wait: {seconds: 0.25}}]
    - fallback: [{check: {key: a.b, less: 0}}, {skill: home}]
    - reactive_fallback: [{check: {key: a.b, exists: false}}, {skill: lift}]
    - selector: {memory: false, children: [{skill: home}]}
    - parallel: {success: one, children: [{skill: home}, {wait: {seconds: 1}}]}
    - retry: {attempts: $params.n, child: {skill: home}}
    - retry: {attempts: 9223372036854775807, child: {skill: home}}
    - repeat: {times: forever, child: {inverter: {check: {key: a.b, in: [1, 2]}}}}
    - timeout: {seconds: 15, child: {skill: open_gripper, with: {width_mm: 40}}}
    - timeout: {seconds: 0.0005, child: {skill: home}}
    - delay: {seconds: 0.5, child: {force_success: {skill: home}}}
    - force_failure: {oneshot: {skill: home}}
    - guard: {condition: {check: {key: a.b, greater: 0}}, child: {skill: mpc_grasp, out: {width: g.w}}}
    - subtree: {use: probe, with: {n: $params.n}, remap: {p.out: k.y}}
    - {skill: capture_reference, name: ref}
    - {set: {key: k.z, value: '{k.x}', name: copy}}
"""


def stubbed(xml: str) -> tuple[str, list[str]]:
    """The XML as handed to BT.CPP with port-less stubs, and every port a modelled node has that
    its model does not declare (BT.CPP's check, made here because the stubs declare none)."""
    root = ET.fromstring(xml)
    models = {m.get("ID"): m for m in root.find("TreeNodesModel") if m.tag != "SubTree"}
    undeclared = []
    for tree in root.findall("BehaviorTree"):
        for el in tree.iter():
            model = models.get(el.tag)
            if model is None:
                continue
            ports = {p.get("name") for p in model if p.tag in ("input_port", "output_port", "inout_port")}
            undeclared += [f"<{el.tag}> {a}" for a in el.attrib if a != "name" and a not in ports]
            for a in [a for a in el.attrib if a != "name"]:
                del el.attrib[a]
            if model.tag == "Control":
                el.tag = "Sequence"
    return ET.tostring(root, encoding="unicode"), undeclared


def factory(xml: str) -> btcpp.BehaviorTreeFactory:
    """A BT.CPP factory with a stub for every node the exported model lists, by its category."""
    f = btcpp.BehaviorTreeFactory()
    register = {
        "Action": f.register_simple_action,
        "Condition": f.register_simple_condition,
        "Decorator": f.register_simple_decorator,
    }
    for m in ET.fromstring(xml).find("TreeNodesModel"):
        if m.tag in register:
            register[m.tag](m.get("ID"), lambda node: SUCCESS)
        else:
            assert m.tag in ("SubTree", "Control"), m.tag
    return f


def btcpp_creates(files: dict[str, str], main: str, folder: Path) -> None:
    """BT.CPP creates the tree of ``main`` among the exported ``files`` (name -> XML), all written
    stubbed into ``folder`` (an ``<include>`` is read from beside the including file)."""
    for name, xml in files.items():
        text, undeclared = stubbed(xml)
        assert not undeclared, f"{name}: ports the TreeNodesModel does not declare: {undeclared}"
        (folder / name).write_text(text, encoding="utf-8")
    tree = factory(files[main]).create_tree_from_file(str(folder / main))
    assert tree.root_node() is not None


def loader() -> TreeLoader:
    return TreeLoader(REGISTRY, CONFIG)


def test_every_shipped_tree_is_read_by_behaviortree_cpp(tmp_path: Path) -> None:
    xmls = {f"{p.stem}.xml": export_tree(str(p), loader, REGISTRY) for p in SHIPPED}
    for name in xmls:
        btcpp_creates(xmls, name, tmp_path)


def test_a_tree_of_every_node_kind_is_read_by_behaviortree_cpp(tmp_path: Path) -> None:
    path = tmp_path / "every_kind.yaml"
    path.write_text(EVERY_KIND, encoding="utf-8")
    xml = export_tree(str(path), loader, REGISTRY)
    ids = {el.tag for el in ET.fromstring(xml).iter()}
    assert {"Guard", "Check", "Wait", "timeout", "Retry", "RetryUntilSuccessful", "Repeat"} <= ids
    btcpp_creates({"every_kind.xml": xml}, "every_kind.xml", tmp_path)


def test_the_model_lists_every_kind_the_tree_uses_with_its_ports(tmp_path: Path) -> None:
    path = tmp_path / "every_kind.yaml"
    path.write_text(EVERY_KIND, encoding="utf-8")
    root = ET.fromstring(export_tree(str(path), loader, REGISTRY))
    models = {m.get("ID"): m for m in root.find("TreeNodesModel")}
    grasp = {p.get("name"): p for p in models["mpc_grasp"]}
    assert models["mpc_grasp"].tag == "Action" and models["Check"].tag == "Condition"
    assert models["Guard"].tag == "Control" and models["timeout"].tag == "Decorator"
    assert grasp["width"].tag == "output_port" and grasp["width"].get("default") == "{grasp.width_mm}"
    assert grasp["tolerance"].get("default") == "0.05" and grasp["tolerance"].get("type") == "double"
    assert (grasp["approach_speed_mm_s"].text or "").endswith("[mm/s]")
    assert {p.get("name") for p in models["Check"]} == {
        "key",
        "equals",
        "not_equals",
        "in",
        "less",
        "greater",
        "exists",
    }


def test_behaviortree_cpp_refuses_what_the_stubs_do_not_know(tmp_path: Path) -> None:
    """The check has teeth: a node the model does not list, and a built-in's bad port value."""
    path = tmp_path / "t.yaml"
    path.write_text("name: t\nroot: {timeout: {seconds: 2, child: {skill: home}}}\n", encoding="utf-8")
    xml = export_tree(str(path), loader, REGISTRY)
    unlisted = xml.replace('<Action ID="home">', '<Action ID="not_home">')
    with pytest.raises(RuntimeError, match="Node not recognized: home"):
        btcpp_creates({"t.xml": unlisted}, "t.xml", tmp_path)
    with pytest.raises(RuntimeError, match="msec"):
        btcpp_creates({"t.xml": xml.replace('msec="2000"', 'msec="soon"')}, "t.xml", tmp_path)
    _, undeclared = stubbed(xml.replace("<home/>", '<home speed="1"/>'))
    assert undeclared == ["<home> speed"]


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(tree=trees())
def test_generated_trees_are_read_by_behaviortree_cpp(tree: dict, tmp_path: Path) -> None:
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump(tree, sort_keys=False, allow_unicode=True), encoding="utf-8")
    btcpp_creates({"t.xml": export_tree(str(path), loader, REGISTRY)}, "t.xml", tmp_path)
