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


LITERALS = [
    True,
    False,
    3,
    -0,
    0.25,
    1e-05,
    0.00001,
    -0.0,
    5e-324,
    1e300,
    -1.7976931348623157e308,
    2.0,
    float("nan"),
    float("inf"),
    float("-inf"),
    2**64,
    int("7" * 4000),
    "above_bin",
    "5",
    "-0.0",
    "1e-05",
    "nan",
    "inf",
    "True",
    "yes",
    "null",
    "",
    " ",
    "json:x",
    "[1, 2]",
    "{a.b}",
    "$x",
    "a\nb\tc\rd",
    "\x00\x01",
    "\ufffe",
    "日本😀",
    'q"uote',
    [1, "a"],
    {"k": 1},
    [0.1, [-0.0, {"x": "1e5"}]],
    None,
]


@pytest.mark.parametrize("value", LITERALS, ids=[repr(v)[:30] for v in LITERALS])
def test_literals_read_back_as_the_same_value_of_the_same_type(value) -> None:
    text = literal(value)
    back = parse_literal(text)
    assert repr(back) == repr(value) and type(back) is type(value), text  # repr: nan, -0.0, 1 vs 1.0
    assert not re.search("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]", text)  # XML can carry it


@pytest.mark.parametrize(
    ("text", "typ", "value"),
    [
        ("1e-05", None, 1e-05),
        ("1E5", None, 100000.0),
        (".5", None, 0.5),
        ("+3", None, 3),
        ("007", None, 7),
        ("TRUE", None, True),
        ("yes", None, "yes"),
        ("null", None, "null"),
        ("[1, 2]", None, [1, 2]),
        ("[x", None, "[x"),
        ("5", "string", "5"),
        ("above_bin", "pose", "above_bin"),
        ("[0, 0, 1, 0, 0, 0]", "pose", [0, 0, 1, 0, 0, 0]),
        ("a;2", "list", ["a", 2]),
        ("1", "boolean", True),
        ("{x}", "number", "{x}"),
        ("json:[1e-05]", None, [1e-05]),
    ],
)
def test_text_written_by_hand_reads_as_btcpp_would(text: str, typ: str | None, value) -> None:
    assert parse_literal(text, typ) == value


@pytest.mark.parametrize(
    ("text", "typ", "why"),
    [
        ("1e400", None, "out of the range of a double"),
        ("-1e-400", None, "out of the range of a double"),
        ("json:[1e400]", None, "out of the range of a double"),
        ("9" * 5000, None, "number too long: 5000 digits"),
        ("json:{", None, "bad JSON"),
        ("json:" + "[" * 200 + "]" * 200, None, "nests deeper than 100 levels"),
        ("high", "number", "expected a number, got 'high'"),
        ("maybe", "boolean", "expected true or false"),
    ],
)
def test_unreadable_literals_say_why(text: str, typ: str | None, why: str) -> None:
    with pytest.raises(ValueError, match=re.escape(why)):
        parse_literal(text, typ)


def test_a_tiny_number_keeps_its_meaning(tmp_path: Path, capsys) -> None:
    """Issue 20: 0.00001 was written 1e-05 and read back as text; the tree that succeeded failed."""
    tree = tmp_path / "t.yaml"
    tree.write_text(
        "name: t\nroot:\n  sequence:\n    children:\n      - set: {key: a.g, value: 0.00001}\n"
        "      - check: {key: a.g, less: 0.001}\n      - wait: {seconds: 0.00001}\n",
        encoding="utf-8",
    )
    assert main(["--tree", str(tree), "--no-record"]) == 0
    assert main(["show", str(tree), "--format", "btcpp", "--out", str(tmp_path / "t.xml")]) == 0
    assert 'value="1e-05"' in (tmp_path / "t.xml").read_text(encoding="utf-8")
    assert main(["import-btcpp", str(tmp_path / "t.xml"), "--out", str(tmp_path / "back.yaml")]) == 0
    back = (tmp_path / "back.yaml").read_text(encoding="utf-8")
    assert "value: 1.0e-05" in back and "seconds: 1.0e-05" in back
    assert main(["--tree", str(tmp_path / "back.yaml"), "--no-record"]) == 0


@pytest.mark.parametrize(
    ("seconds", "xml"),
    [
        (15, '<Timeout msec="15000">'),
        (0.5, '<Timeout msec="500">'),
        (1.5, '<Timeout msec="1500">'),
        (8.0, '<timeout seconds="8.0">'),
        (0.0005, '<timeout seconds="0.0005">'),
        (1.0000000001, '<timeout seconds="1.0000000001">'),
    ],
)
def test_durations_are_whole_milliseconds_only_when_they_read_back_the_same(
    seconds: float, xml: str, cfg: dict, tmp_path: Path
) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text(
        f"name: t\nroot: {{timeout: {{seconds: {seconds!r}, child: {{skill: home}}}}}}\n", encoding="utf-8"
    )
    text = export_tree(str(tree), lambda: loader(cfg), builtin_registry())
    assert xml in text
    back = import_xml(text, "t.xml", builtin_registry())["root"]["timeout"]["seconds"]
    assert repr(back) == repr(seconds)


def test_kinds_btcpp_spells_otherwise_keep_their_node_names(cfg: dict, tmp_path: Path) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text(
        "name: t\nroot:\n  sequence:\n    children:\n      - fallback: [{skill: home}]\n"
        "      - fallback: [{skill: lift}]\n      - sequence: {memory: false, children: [{skill: home}]}\n",
        encoding="utf-8",
    )
    original = loader(cfg).load(str(tree))
    xml = export_tree(str(tree), lambda: loader(cfg), builtin_registry())
    assert '<Fallback name="fallback_1">' in xml and '<ReactiveSequence name="sequence">' in xml
    (tmp_path / "t.xml").write_text(xml, encoding="utf-8")
    assert main(["import-btcpp", str(tmp_path / "t.xml"), "--out", str(tmp_path / "back.yaml")]) == 0
    assert loader(cfg).load(str(tmp_path / "back.yaml")).paths() == original.paths()


def test_every_error_of_the_imported_tree_is_at_its_xml(capsys, tmp_path: Path) -> None:
    """The loader validates the imported tree; its errors point at the elements and attributes
    that produced each node, in the XML file, all of them in one pass."""
    xml = (
        '<root BTCPP_format="4" main_tree_to_execute="m">\n'
        '  <BehaviorTree ID="m">\n'
        "    <Sequence>\n"
        '      <lift height_mm="9999"\n'
        '            speed_mm_s="-1"/>\n'
        '      <SubTree ID="s" x="fast"/>\n'
        "    </Sequence>\n"
        "  </BehaviorTree>\n"
        '  <BehaviorTree ID="s"><Wait seconds="{x}"/></BehaviorTree>\n'
        '  <TreeNodesModel><SubTree ID="s"><input_port name="x" default="-3"/></SubTree></TreeNodesModel>\n'
        "</root>\n"
    )
    path = tmp_path / "bad.xml"
    path.write_text(xml, encoding="utf-8")
    assert main(["import-btcpp", str(path), "--out", str(tmp_path / "out.yaml")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert [line.split(": error: ")[0] for line in err] == [f"{path}:4:13", f"{path}:5:13", f"{path}:9:30"]
    assert "lift.height_mm: expected a number in (0, 500] mm, got 9999" in err[0]
    assert "lift.speed_mm_s" in err[1]
    assert "wait.seconds: expected a number >= 0, got 'fast'" in err[2]  # where the parameter is used
    assert not (tmp_path / "out.yaml").exists()


def test_an_import_stops_after_a_hundred_errors(tmp_path: Path) -> None:
    xml = (
        '<root BTCPP_format="4"><BehaviorTree ID="m"><Sequence>'
        + "<nope/>" * 500
        + "</Sequence></BehaviorTree></root>"
    )
    with pytest.raises(InputError) as info:
        import_xml(xml, "x.xml", builtin_registry())
    lines = str(info.value).splitlines()
    assert len(lines) == 101 and lines[-1] == "x.xml: error: stopped after 100 errors"


def test_a_byte_order_mark_and_a_utf8_declaration_are_fine() -> None:
    xml = (
        '\ufeff<?xml version="1.0" encoding="utf-8"?>'
        '<root BTCPP_format="4"><BehaviorTree ID="m"><home/></BehaviorTree></root>'
    )
    assert import_xml(xml.encode("utf-8"), "x.xml", builtin_registry())["root"] == {"skill": "home"}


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
    assert main(["show", "singulation", "--format", "btcpp", "--out", str(out)]) == 0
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
                "--out",
                str(tmp_path / "s.xml"),
            ]
        )
        == 0
    )
    assert main(["import-btcpp", str(tmp_path / "s.xml"), "--out", str(tmp_path / "s.yaml")]) == 0
    assert (tmp_path / "s.yaml").read_text(encoding="utf-8").startswith("# imported from s.xml")
