"""BehaviorTree.CPP v4 XML export (show --format btcpp) and import (import-btcpp)."""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bt_gripper.btcpp import export_tree, import_xml, literal, parse_literal
from bt_gripper.cli import main
from bt_gripper.engine.config import load_config
from bt_gripper.engine.loader import TreeLoader
from bt_gripper.engine.registry import builtin_registry
from bt_gripper.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "trees").glob("*.yaml"))
BUILTIN_IDS = {
    "Sequence",
    "ReactiveSequence",
    "Fallback",
    "ReactiveFallback",
    "Parallel",
    "Inverter",
    "ForceSuccess",
    "ForceFailure",
    "RunOnce",
    "RetryUntilSuccessful",
    "Repeat",
    "Timeout",
    "Delay",
    "SetBlackboard",
    "SubTree",
}
REF = re.compile(r"^\{[^{}\s]+\}$")


@pytest.fixture(scope="module")
def cfg() -> dict:
    return load_config(None, [], {}).data


def loader(cfg: dict) -> TreeLoader:
    return TreeLoader(builtin_registry(), cfg)


@pytest.mark.parametrize("tree_file", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_round_trip_gives_an_equivalent_tree(tree_file: Path, cfg: dict, tmp_path: Path) -> None:
    """YAML -> XML -> YAML for every shipped tree: the loaded trees are the same, node for node."""
    for other in SHIPPED:  # file subtrees resolve beside the imported file, as in trees/
        xml = export_tree(str(other), lambda: loader(cfg), builtin_registry())
        (tmp_path / f"{other.stem}.xml").write_text(xml, encoding="utf-8")
    xml_file = tmp_path / f"{tree_file.stem}.xml"
    out = tmp_path / f"{tree_file.stem}.yaml"
    assert main(["import-btcpp", str(xml_file), "--out", str(out)]) == 0
    for other in SHIPPED:
        if other != tree_file:
            assert (
                main(
                    [
                        "import-btcpp",
                        str(tmp_path / f"{other.stem}.xml"),
                        "--out",
                        str(tmp_path / f"{other.stem}.yaml"),
                    ]
                )
                == 0
            )
    original = loader(cfg).load(str(tree_file)).resolved()
    back = loader(cfg).load(str(out)).resolved()
    assert back == original


@pytest.mark.parametrize("tree_file", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_xml_follows_btcpp_v4_conventions(tree_file: Path, cfg: dict) -> None:
    root = ET.fromstring(export_tree(str(tree_file), lambda: loader(cfg), builtin_registry()))
    assert root.tag == "root" and root.get("BTCPP_format") == "4"
    trees = {t.get("ID"): t for t in root.findall("BehaviorTree")}
    assert root.get("main_tree_to_execute") in trees
    model = root.find("TreeNodesModel")
    assert model is not None
    models = {m.get("ID"): m for m in model}
    included = {Path(i.get("path")).stem for i in root.findall("include")}
    skills = {m.name: m for m in builtin_registry().manifests()}
    # every skill has a model with each parameter's type, default and description
    for name, m in skills.items():
        entry = models[name]
        assert entry.tag == "Action"
        ports = {p.get("name"): p for p in entry.findall("input_port")}
        for pname, param in m.params.items():
            assert ports[pname].get("type"), (name, pname)
            assert (ports[pname].text or "").startswith(param.description)
            if param.default is not None and not param.required:
                assert parse_literal(ports[pname].get("default"), param.type) == param.default
        assert {p.get("name") for p in entry.findall("output_port")} == set(m.outputs)
    for tree_id, tree in trees.items():
        assert models[tree_id].tag == "SubTree"  # each tree's ports (its params) are modelled
        assert len(list(tree)) == 1
        for el in tree.iter():
            if el is tree:
                continue
            assert el.tag in BUILTIN_IDS or el.tag in models, el.tag
            if el.tag == "SubTree":
                assert el.get("_autoremap") == "true"
                target = el.get("ID")
                assert target in trees or target in included
                declared = {p.get("name") for p in models[target].findall("input_port")}
                for port, value in el.attrib.items():
                    if port in ("ID", "name", "_autoremap"):
                        continue
                    # a SubTree port is a declared parameter or a remap to the caller's {key}
                    assert port in declared or REF.match(value), (port, value)
            elif el.tag in skills:
                m = skills[el.tag]
                for port, value in el.attrib.items():
                    assert port == "name" or port in m.params or port in m.outputs or port in m.inputs
                    if port in m.outputs:
                        assert REF.match(value)  # outputs are remapped with {key}


def test_parameters_become_subtree_ports_read_as_keys(cfg: dict) -> None:
    xml = export_tree("singulation", lambda: loader(cfg), builtin_registry())
    root = ET.fromstring(xml)
    grasp = root.find("BehaviorTree[@ID='grasp']")
    assert grasp.find(".//insert_into_media").get("depth_mm") == "{depth_mm}"
    call = root.find(".//SubTree[@ID='grasp']")
    assert call.get("depth_mm") == "{depth_mm}"  # the caller's own parameter passed on
    assert (
        root.find("TreeNodesModel/SubTree[@ID='grasp']/input_port[@name='depth_mm']").get("default") == "20"
    )
    assert root.find(".//Timeout").get("msec") == "15000"


def test_remap_and_out_use_blackboard_pointers(cfg: dict, tmp_path: Path) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text(
        "name: t\nsubtrees:\n  inner:\n    root:\n      skill: mpc_grasp\n"
        "      out: {width: inner.width_mm}\n"
        "root:\n  sequence:\n    children:\n      - subtree: {use: inner, remap: {inner.width_mm: outer.w}}\n"
        "      - timeout: {seconds: 0.0005, child: {wait: {seconds: 1}}}\n"
        "      - check: {key: a.b, in: [x, '5', 3]}\n",
        encoding="utf-8",
    )
    xml = export_tree(str(tree), lambda: loader(cfg), builtin_registry())
    root = ET.fromstring(xml)
    assert root.find(".//SubTree").get("inner.width_mm") == "{outer.w}"
    assert root.find(".//mpc_grasp").get("width") == "{inner.width_mm}"
    assert root.find(".//timeout").get("seconds") == "0.0005"  # not whole ms: our own node
    back = import_xml(xml, "t.xml", builtin_registry())
    assert back["root"]["sequence"]["children"][2]["check"]["in"] == ["x", "5", 3]
    assert back["subtrees"]["inner"]["root"]["out"] == {"width": "inner.width_mm"}
    original = loader(cfg).load(str(tree)).resolved()
    out = tmp_path / "back.yaml"
    (tmp_path / "t.xml").write_text(xml, encoding="utf-8")
    assert main(["import-btcpp", str(tmp_path / "t.xml"), "--out", str(out)]) == 0
    assert loader(cfg).load(str(out)).resolved() == original


@pytest.mark.parametrize(
    "value", [True, 3, 0.25, "above_bin", "5", "yes", "json:x", [1, "a"], {"k": 1}, None]
)
def test_literals_read_back_as_written(value) -> None:
    assert parse_literal(literal(value)) == value


def test_unknown_nodes_and_ports_are_located(capsys, tmp_path: Path) -> None:
    xml = (
        '<root BTCPP_format="4" main_tree_to_execute="m">\n'
        '  <BehaviorTree ID="m">\n'
        "    <Sequence>\n"
        '      <mpc_grasp c_desird="5000"/>\n'
        "      <mpc_grab/>\n"
        '      <Timeout msec="100"><home/><home/></Timeout>\n'
        "    </Sequence>\n"
        "  </BehaviorTree>\n"
        "</root>\n"
    )
    path = tmp_path / "bad.xml"
    path.write_text(xml, encoding="utf-8")
    assert main(["import-btcpp", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:4:18: error: mpc_grasp: unknown port 'c_desird' (did you mean 'c_desired'?)" in err
    assert f"{path}:5:7: error: unknown node 'mpc_grab' (did you mean 'mpc_grasp'?)" in err
    assert f"{path}:6:7: error: Timeout: expected exactly one child, got 2" in err


def test_bad_values_and_xml_are_located(tmp_path: Path) -> None:
    reg = builtin_registry()
    with pytest.raises(InputError) as info:
        import_xml(
            '<root BTCPP_format="4"><BehaviorTree ID="m">\n<lift height_mm="high"/></BehaviorTree></root>',
            "x.xml",
            reg,
        )
    assert "x.xml:2:7" in str(info.value) and "expected a number" in str(info.value)
    with pytest.raises(InputError) as info:
        import_xml('<root BTCPP_format="4">\n  <BehaviorTree ID="m">\n</root>', "y.xml", reg)
    assert "y.xml:3:" in str(info.value) and "not well-formed" in str(info.value)
    with pytest.raises(InputError) as info:
        import_xml(
            '<root BTCPP_format="4"><BehaviorTree ID="m"><SubTree ID="nope"/></BehaviorTree></root>',
            "z.xml",
            reg,
        )
    assert "SubTree 'nope'" in str(info.value)


def test_show_format_btcpp_writes_the_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "s.xml"
    assert main(["show", "singulation", "--format", "btcpp", "--output", str(out)]) == 0
    assert out.read_text(encoding="utf-8").startswith(
        '<?xml version="1.0" encoding="UTF-8"?>\n<root BTCPP_format="4"'
    )
    assert main(["show", "singulation", "--format", "btcpp"]) == 0
    assert "<TreeNodesModel>" in capsys.readouterr().out


def test_imported_tree_is_written_where_asked(tmp_path: Path) -> None:
    shutil.copy(ROOT / "trees" / "singulation.yaml", tmp_path / "singulation.yaml")
    assert (
        main(
            [
                "show",
                str(tmp_path / "singulation.yaml"),
                "--format",
                "btcpp",
                "--output",
                str(tmp_path / "s.xml"),
            ]
        )
        == 0
    )
    assert main(["import-btcpp", str(tmp_path / "s.xml"), "--out", str(tmp_path / "s.yaml")]) == 0
    assert (tmp_path / "s.yaml").read_text(encoding="utf-8").startswith("# imported from s.xml")
