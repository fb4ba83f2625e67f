"""Hostile input to ``import-btcpp`` and ``show --format btcpp``: each case ends in exit status 2
with one located error line (the XML file, at the line and column where there is one), quickly,
in bounded memory and with no traceback (see ``tests/hostile.py``)."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from hostile import cli, refused

XML = "t.xml"


def tree(inner: str, extra: str = "", main: str = "m") -> str:
    """A BT.CPP file whose main tree ``m`` holds ``inner`` (at line 3, column 5)."""
    return (
        f'<root BTCPP_format="4" main_tree_to_execute="{main}">\n  <BehaviorTree ID="m">\n'
        f"    {inner}\n  </BehaviorTree>\n{extra}</root>\n"
    )


def where(text: str, needle: str, nth: int = 1) -> tuple[int, int]:
    """1-based line and column (in characters) of the ``nth`` ``needle`` in ``text``."""
    at = -1
    for _ in range(nth):
        at = text.index(needle, at + 1)
    line = text.count("\n", 0, at) + 1
    return line, at - (text.rfind("\n", 0, at) + 1) + 1


@dataclass
class Case:
    id: str
    build: Callable[[Path], list[str]]  # writes what it needs into the folder, returns argv
    gist: str
    place: str = XML
    at: tuple[int, int] | None = None  # None: an error of the whole file (no line)
    max_s: float = 5.0


CASES: list[Case] = []


def xml_case(
    id: str,
    content: str | bytes,
    gist: str,
    at: str | tuple[int, int] | None = None,
    *,
    argv: tuple[str, ...] = (),
    max_s: float = 5.0,
) -> None:
    """A case importing ``content`` as t.xml (with more ``argv``); ``at`` is the expected line
    and column, or the text found there."""
    text = content if isinstance(content, str) else content.decode("utf-8", "replace")
    place = where(text, at) if isinstance(at, str) else at

    def build(folder: Path) -> list[str]:
        path = folder / XML
        path.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
        return ["import-btcpp", XML, *argv]

    CASES.append(Case(id, build, gist, XML, place, max_s))


def case(
    id: str,
    build: Callable[[Path], list[str]],
    gist: str,
    place: str = XML,
    at: tuple[int, int] | None = None,
    max_s: float = 5.0,
) -> None:
    CASES.append(Case(id, build, gist, place, at, max_s))


def write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    path.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
    return path


OK = tree('<lift height_mm="10"/>')

# -- sizes and counts, refused before or while parsing ----------------------------------------
case(
    "dev zero",
    lambda f: ["import-btcpp", "/dev/zero"],
    "larger than the cap of 8 MiB (inputs.xml_mib",
    place="/dev/zero",
)
xml_case(
    "a 9 MB file is refused at once",
    OK.replace("</root>", "<!--" + "x" * 9_000_000 + "--></root>"),
    "is 8.6 MiB, above the cap of 8 MiB (inputs.xml_mib",
    max_s=2.0,
)
case(
    "a 50 MB attribute is refused at once",
    lambda f: [
        "import-btcpp",
        str(write(f, XML, tree('<SetBlackboard output_key="a.b" value="' + "x" * 50_000_000 + '"/>'))),
    ],
    "is 47.7 MiB, above the cap of 8 MiB (inputs.xml_mib",
    place=XML,
    max_s=2.0,
)
xml_case(
    "the size cap is the config's",
    OK + " " * 3000,
    "above the cap of 0.001 MiB (inputs.xml_mib",
    argv=("--set", "inputs.xml_mib=0.001"),
)
xml_case(
    "a 100 KiB attribute",
    tree('<SetBlackboard output_key="a.b" value="' + "x" * 100_000 + '"/>'),
    "attribute 'value' is 98 KiB, above the cap of 64 KiB (inputs.xml_attribute_kib",
    "value=",
)
xml_case(
    "the attribute cap is the config's",
    tree('<SetBlackboard output_key="a.b" value="' + "é" * 1000 + '"/>'),
    "is 2 KiB, above the cap of 1 KiB",
    "value=",
    argv=("--set", "inputs.xml_attribute_kib=1"),
)
SIBLINGS = tree("<Sequence>" + "<home/>" * 200_000 + "</Sequence>")
xml_case(
    "200,000 siblings",
    SIBLINGS,
    "more than 30000 elements (inputs.xml_elements",
    where(SIBLINGS, "<home/>", 30_000 - 3 + 1),
)
xml_case(
    "the element cap is the config's",
    tree("<Sequence>" + "<home/>" * 20 + "</Sequence>"),
    "more than 10 elements (inputs.xml_elements",
    (3, 15 + 7 * 7),
    argv=("--set", "inputs.xml_elements=10"),
)
DEEP = tree("<Sequence>" * 120 + "<home/>" + "</Sequence>" * 120)
xml_case(
    "XML nested 120 deep",
    DEEP,
    "elements nest deeper than 100 levels (inputs.nesting",
    where(DEEP, "<Sequence>", 99),
)
xml_case(
    "the nesting cap is the config's",
    tree("<Inverter>" * 8 + "<home/>" + "</Inverter>" * 8),
    "nest deeper than 5 levels",
    (3, 5 + 3 * 10),
    argv=("--set", "inputs.nesting=5"),
)
NODES = tree("<Inverter>" * 80 + "<home/>" + "</Inverter>" * 80)
xml_case("nodes nested 80 deep", NODES, "nodes nested deeper than 64 levels", where(NODES, "<Inverter>", 65))
xml_case(
    "a tree of more than 1 MiB of YAML",
    tree(
        "<Sequence>"
        + "".join(f'<SetBlackboard output_key="k.a{i}" value="{"v" * 90}"/>' for i in range(12_000))
        + "</Sequence>"
    ),
    "KiB of YAML, above the 1024 KiB a tree file may have",
)
MANY_VALUES = tree(
    "<Sequence>"
    + "".join(
        f'<SetBlackboard output_key="k.a{i}" value="json:[{",".join(["1"] * 30_000)}]"/>' for i in range(7)
    )
    + "</Sequence>"
)
xml_case(
    "JSON values of more than 200,000 items",
    MANY_VALUES,
    "the tree would hold more than 200000 values, more than a tree file may",
    where(MANY_VALUES, "value=", 7),
)
REMAPS = tree(
    '<SubTree ID="s" ' + " ".join(f'k{i}.a="{{b.c}}"' for i in range(200_001)) + "/>",
    extra='  <BehaviorTree ID="s"><home/></BehaviorTree>\n',
)
xml_case(
    "a SubTree of 200,001 remaps",
    REMAPS,
    "the tree would hold more than 200000 values",
    where(REMAPS, "k200000.a="),
)
xml_case(
    "a 5000-digit number",
    tree(f'<SetBlackboard output_key="a.b" value="{"9" * 5000}"/>'),
    "SetBlackboard.value: number too long: 5000 digits",
    "value=",
)
xml_case(
    "a number beyond a double",
    tree('<Wait seconds="1e400"/>'),
    "out of the range of a double: '1e400'",
    "seconds=",
)
xml_case(
    "a number that underflows to zero",
    tree('<Wait seconds="1e-400"/>'),
    "out of the range of a double",
    "seconds=",
)

# -- encodings ---------------------------------------------------------------------------------
xml_case(
    "a byte that is not UTF-8",
    OK.replace("lift", "li\xe9ft", 1).encode("latin-1"),
    "the BT.CPP XML file is not UTF-8 text (byte 0xe9)",
    (3, 8),
)
LATIN = '<?xml version="1.0" encoding="ISO-8859-1"?>\n' + tree('<lift name="caf\xe9"/>')
xml_case(
    "declared ISO-8859-1",
    LATIN.encode("latin-1"),
    "it declares encoding 'ISO-8859-1', but BehaviorTree.CPP reads UTF-8 only",
    where(LATIN, "\xe9"),
)
xml_case("UTF-16", ('<?xml version="1.0" encoding="UTF-16"?>' + OK).encode("utf-16"), "it is UTF-16", (1, 1))
xml_case("an image, not XML", b"\x89PNG\r\n\x1a\n" + b"\0" * 64, "not UTF-8 text (byte 0x89)", (1, 1))
xml_case(
    "an attribute with a raw control character",
    tree('<lift name="a\x01b"/>'),
    "not well-formed (invalid token)",
    "\x01",
)
xml_case(
    "a character reference XML cannot carry",
    tree('<lift name="a&#1;b"/>'),
    "reference to invalid character number",
    "&#1;",
)

# -- DOCTYPE, entities, XXE ----------------------------------------------------------------------
LOL = "".join(f'<!ENTITY l{i} "{f"&l{i - 1};" * 10}">' for i in range(1, 10))
BOMB = f'<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY l0 "lol">{LOL}]>\n' + tree(
    '<SetBlackboard output_key="a.b" value="&l9;"/>'
)
xml_case("billion laughs", BOMB, "a DOCTYPE is not part of BT.CPP XML", (2, 1))
XXE = '<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n' + tree(
    '<SetBlackboard output_key="a.b" value="a"/>&x;'
)
xml_case("an external entity", XXE, "a DOCTYPE is not part of BT.CPP XML", (1, 1))
xml_case(
    "an external parameter entity",
    '<!DOCTYPE r [<!ENTITY % p SYSTEM "http://127.0.0.1:9/x.dtd"> %p;]>\n' + OK,
    "DOCTYPE",
    (1, 1),
)
xml_case(
    "an internal entity",
    '<!DOCTYPE r [<!ENTITY x "10">]>\n' + tree('<lift height_mm="&x;"/>'),
    "DOCTYPE",
    (1, 1),
)
xml_case("an undefined entity", tree('<lift height_mm="&x;"/>'), "undefined entity", (3, 5))

# -- XML that is not well-formed, or not BT.CPP's ------------------------------------------------
xml_case("an empty file", "", "the BT.CPP XML file is empty")
xml_case("only white space", " \n\t\n", "the BT.CPP XML file is empty")
xml_case(
    "an unclosed tag",
    '<root BTCPP_format="4">\n  <BehaviorTree ID="m">\n    <home/>\n',
    "not well-formed XML: no element found",
    (4, 1),
)
xml_case("a mismatched tag", tree("<Sequence><home/></Fallback>"), "mismatched tag", "Fallback>")
xml_case("junk after the root", OK + "<root/>", "junk after document element", (6, 1))
xml_case(
    "the wrong root",
    '<BehaviorTree ID="m"><home/></BehaviorTree>',
    "expected <root>, got <BehaviorTree>",
    (1, 1),
)
xml_case("BTCPP_format 3", OK.replace('"4"', '"3"', 1), 'expected BTCPP_format="4" on <root>', (1, 7))
xml_case("no BehaviorTree", '<root BTCPP_format="4"><TreeNodesModel/></root>', "no <BehaviorTree>", (1, 1))
xml_case("a BehaviorTree without ID", OK.replace(' ID="m"', ""), "<BehaviorTree> without ID", (2, 3))
DUP = tree("<home/>", extra='  <BehaviorTree ID="m"><lift/></BehaviorTree>\n')
xml_case(
    "duplicate BehaviorTree IDs",
    DUP,
    "BehaviorTree 'm' given twice (first at line 2)",
    where(DUP, 'ID="m"', 2),
)
xml_case(
    "main_tree_to_execute names no tree",
    tree("<home/>", main="mian"),
    "main_tree_to_execute 'mian' is not a BehaviorTree ID",
    (1, 24),
)
xml_case("two root nodes", tree("<home/><lift/>"), "BehaviorTree 'm': expected one root node, got 2", (2, 3))
xml_case(
    "an element that is not BT.CPP's in <root>",
    tree("<home/>", extra="  <Foo/>\n"),
    "unexpected <Foo> in <root>",
    (5, 3),
)
xml_case("an include without path", tree("<home/>", extra="  <include/>\n"), "<include> without path", (5, 3))
MODELS = tree("<home/>", extra='  <TreeNodesModel><SubTree ID="m"/><SubTree ID="m"/></TreeNodesModel>\n')
xml_case("a SubTree model given twice", MODELS, "SubTree model 'm' given twice", where(MODELS, 'ID="m"', 3))

# -- nodes and ports -----------------------------------------------------------------------------
xml_case("an unknown node ID", tree('<Action ID="fly"/>'), "unknown node 'fly'", (3, 5))
xml_case(
    "an unknown node", tree("<mpc_grab/>"), "unknown node 'mpc_grab' (did you mean 'mpc_grasp'?)", (3, 5)
)
xml_case("an Action without ID", tree("<Action/>"), "<Action> without ID", (3, 5))
xml_case("a node name of 1 MB", tree("<" + "x" * 1_000_000 + "/>"), "unknown node 'xxxx", (3, 5))
xml_case(
    "an unknown port",
    tree('<mpc_grasp c_desird="5000"/>'),
    "mpc_grasp: unknown port 'c_desird' (did you mean 'c_desired'?)",
    (3, 16),
)
xml_case(
    "a port name of 1 MB", tree("<home " + "p" * 1_000_000 + '="1"/>'), "home: unknown port 'pppp", (3, 11)
)
ATTRS = tree('<lift\n        name="l"\n        height_mm="high"/>')
xml_case(
    "a bad number, on the attribute's own line",
    ATTRS,
    "lift.height_mm: expected a number, got 'high'",
    where(ATTRS, "height_mm"),
)
xml_case("an empty number", tree('<Wait seconds=""/>'), "Wait.seconds: expected a number, got ''", (3, 11))
xml_case("a bad boolean", tree('<mpc_grasp hold="maybe"/>'), "expected true or false, got 'maybe'", (3, 16))
xml_case("bad JSON after json:", tree('<move_to pose="json:[1, 2,"/>'), "move_to.pose: bad JSON", (3, 14))
xml_case(
    "a deep json: value",
    tree('<SetBlackboard output_key="a.b" value="json:' + "[" * 5000 + "]" * 5000 + '"/>'),
    "nests deeper than 100 levels (inputs.nesting",
    "value=",
)
xml_case(
    "a JSON number beyond a double",
    tree('<SetBlackboard output_key="a.b" value="json:[1e999]"/>'),
    "out of the range of a double",
    "value=",
)
BAD_DEFAULT = tree(
    '<SubTree ID="s"/>',
    extra='  <BehaviorTree ID="s"><home/></BehaviorTree>\n  <TreeNodesModel>'
    '<SubTree ID="s"><input_port name="x" default="json:{bad"/></SubTree></TreeNodesModel>\n',
)
xml_case("a bad SubTree default", BAD_DEFAULT, "input_port.default: bad JSON", where(BAD_DEFAULT, "default="))
BAD_META = tree(
    "<home/>",
    extra='  <TreeNodesModel><SubTree ID="m"><MetadataFields><Metadata blackboard="json:{"/>'
    "</MetadataFields></SubTree></TreeNodesModel>\n",
)
xml_case("bad blackboard metadata", BAD_META, "Metadata.blackboard: bad JSON", where(BAD_META, "blackboard="))
xml_case(
    "Timeout with two children",
    tree('<Timeout msec="100"><home/><home/></Timeout>'),
    "Timeout: expected exactly one child, got 2",
    (3, 5),
)
xml_case("Timeout without msec", tree("<Timeout><home/></Timeout>"), "Timeout: missing port 'msec'", (3, 5))
xml_case("a Sequence without children", tree("<Sequence/>"), "Sequence: needs at least one child", (3, 5))
xml_case("a leaf with children", tree("<home><lift/></home>"), "home: a leaf has no children", (3, 11))
xml_case(
    "a Parallel without a tree form",
    tree('<Parallel success_count="2"><home/><lift/></Parallel>'),
    "Parallel: only success_count -1 (all) or 1 (one)",
    (3, 15),
)
xml_case(
    "RunOnce that skips",
    tree('<RunOnce then_skip="true"><home/></RunOnce>'),
    'only then_skip="false" (oneshot)',
    (3, 14),
)
xml_case(
    "a Check without a test", tree('<Check key="a.b"/>'), "Check: needs 'key' and exactly one of", (3, 5)
)
xml_case(
    "SetBlackboard without a value",
    tree('<SetBlackboard output_key="a.b"/>'),
    "SetBlackboard: needs 'value' and 'output_key'",
    (3, 5),
)
xml_case("a Guard with one child", tree("<Guard><home/></Guard>"), "Guard: expected two children", (3, 5))
xml_case(
    "an output port that is no key",
    tree('<mpc_grasp width="5"/>'),
    "mpc_grasp.width: an output port takes a blackboard key {key}",
    (3, 16),
)
xml_case(
    "a remapped input port", tree('<classify reference="{other.ref}"/>'), "it cannot be remapped", (3, 15)
)
xml_case("a SubTree without ID", tree("<SubTree/>"), "SubTree without ID", (3, 5))
xml_case(
    "a SubTree of no tree",
    tree('<SubTree ID="nope"/>'),
    "SubTree 'nope': no BehaviorTree or <include>",
    (3, 14),
)
SUB_PORT = tree('<SubTree ID="s" x="1"/>', extra='  <BehaviorTree ID="s"><home/></BehaviorTree>\n')
xml_case(
    "a SubTree port that is no parameter", SUB_PORT, "SubTree 's': unknown port 'x'", where(SUB_PORT, 'x="1"')
)

# -- errors of the imported tree, at the XML that produced them ------------------------------------
xml_case(
    "a value out of range",
    tree('<lift height_mm="9999"/>'),
    "lift.height_mm: expected a number in (0, 500] mm, got 9999",
    (3, 11),
)
xml_case(
    "NaN seconds", tree('<Wait name="w" seconds="nan"/>'), "wait.seconds: expected a finite number", (3, 20)
)
xml_case(
    "a negative Timeout",
    tree('<Timeout msec="-5"><home/></Timeout>'),
    "timeout.seconds: expected a number > 0",
    (3, 14),
)
xml_case(
    "Repeat zero times",
    tree('<Repeat num_cycles="0"><home/></Repeat>'),
    "repeat.times: expected an integer",
    (3, 13),
)
xml_case(
    "an unknown pose", tree('<move_to pose="nowhere"/>'), "move_to.pose: unknown pose 'nowhere'", (3, 14)
)
xml_case(
    "a bad blackboard key",
    tree('<SetBlackboard output_key="not a key" value="1"/>'),
    "set.key: expected a blackboard key",
    (3, 20),
)
xml_case(
    "a BehaviorTree ID that is no tree name",
    tree("<home/>").replace('"m"', '"MainTree"'),
    "name: expected [a-z0-9_]+, got 'MainTree'",
    (2, 17),
)
xml_case(
    "a bad rate",
    tree(
        "<home/>",
        extra='  <TreeNodesModel><SubTree ID="m"><MetadataFields>'
        '<Metadata rate_hz="fast"/></MetadataFields></SubTree></TreeNodesModel>\n',
    ),
    "rate_hz: expected a number in (0, 1000] Hz, got 'fast'",
    "rate_hz=",
)
IN_SUB = tree(
    '<SubTree ID="s"/>', extra='  <BehaviorTree ID="s">\n    <Wait seconds="-1"/>\n  </BehaviorTree>\n'
)
xml_case(
    "an error inside a subtree", IN_SUB, "wait.seconds: expected a number >= 0", where(IN_SUB, "seconds=")
)
CYCLE = tree(
    '<SubTree ID="a"/>',
    extra='  <BehaviorTree ID="a"><SubTree ID="b"/></BehaviorTree>\n'
    '  <BehaviorTree ID="b"><Sequence><home/><SubTree ID="a"/></Sequence></BehaviorTree>\n',
)
xml_case(
    "a SubTree cycle",
    CYCLE,
    "subtree include cycle: t.xml -> t.xml#a -> t.xml#b -> t.xml#a",
    where(CYCLE, 'ID="a"', 3),
)
DUP_NAMES = tree('<Sequence><home name="x"/><lift name="x"/></Sequence>')
xml_case(
    "two children of one name",
    DUP_NAMES,
    "duplicate name 'x' among the children",
    where(DUP_NAMES, 'name="x"', 2),
)


# -- the files themselves ------------------------------------------------------------------------
def _folder(f: Path) -> list[str]:
    (f / "dir.xml").mkdir()
    return ["import-btcpp", "dir.xml"]


def _loop(f: Path) -> list[str]:
    (f / "loop.xml").symlink_to(f / "loop.xml")
    return ["import-btcpp", "loop.xml"]


case("a folder as input", _folder, "cannot read the BT.CPP XML file: it is a folder", place="dir.xml")
case(
    "a missing file",
    lambda f: ["import-btcpp", "missing.xml"],
    "No such file or directory",
    place="missing.xml",
)
case("a link to itself", _loop, "Too many levels of symbolic links", place="loop.xml")


# -- where the output goes ------------------------------------------------------------------------
def _import_to(out: str, *more: str) -> Callable[[Path], list[str]]:
    def build(f: Path) -> list[str]:
        write(f, XML, OK)
        write(f, "file", "x")
        write(f, "old.yaml", "name: old\n")
        (f / "link.xml").symlink_to(f / XML)
        return ["import-btcpp", XML, "--out", out, *more]

    return build


case(
    "--out in a missing folder",
    _import_to("no/such/t.yaml"),
    "the folder 'no/such' does not exist",
    place="no/such/t.yaml",
)
case("--out a folder", _import_to("."), "cannot write the YAML tree: it is a folder", place=".")
case("--out below a file", _import_to("file/t.yaml"), "'file' is not a folder", place="file/t.yaml")
case(
    "--out /dev/full",
    _import_to("/dev/full"),
    "cannot write the YAML tree: No space left on device",
    place="/dev/full",
)
case("--out the input", _import_to(XML, "--force"), "--out is the input file", place=XML)
case(
    "--out a link to the input",
    _import_to("link.xml", "--force"),
    "--out is the input file",
    place="link.xml",
)
case(
    "--out an existing file without --force",
    _import_to("old.yaml"),
    "the file exists; add --force",
    place="old.yaml",
)
case(
    "an unknown option",
    _import_to("x.yaml", "--forse"),
    "unrecognized arguments: --forse",
    place="main.py import-btcpp",
)


def _show_to(out: str) -> Callable[[Path], list[str]]:
    def build(f: Path) -> list[str]:
        write(f, "file", "x")
        write(f, "s.yaml", "name: s\nroot: {wait: {seconds: 0.00001}}\n")
        return ["show", "s.yaml", "--format", "btcpp", "--out", out]

    return build


case(
    "show --out in a missing folder",
    _show_to("no/such/s.xml"),
    "the folder 'no/such' does not exist",
    place="no/such/s.xml",
)
case("show --out a folder", _show_to("."), "cannot write the BT.CPP XML file: it is a folder", place=".")
case("show --out below a file", _show_to("file/s.xml"), "'file' is not a folder", place="file/s.xml")
case("show --out /dev/full", _show_to("/dev/full"), "No space left on device", place="/dev/full")
case("show --out the tree itself", _show_to("s.yaml"), "--out is the tree file itself", place="s.yaml")


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_hostile_btcpp_input_is_one_located_error(c: Case, tmp_path: Path) -> None:
    outcome = cli(tmp_path, *c.build(tmp_path))
    match = refused(outcome, place=c.place, contains=c.gist, max_s=c.max_s)
    found = (int(match["line"]), int(match["col"])) if match["line"] else None
    assert found == c.at, outcome.describe()


def test_enough_cases() -> None:
    assert len(CASES) >= 60


def test_a_fifo_is_read_within_the_cap(tmp_path: Path) -> None:
    """A pipe that never ends (or a device) is read up to the cap, not into memory."""
    fifo = tmp_path / "pipe.xml"
    os.mkfifo(fifo)

    def feed() -> None:
        try:
            with open(fifo, "wb") as fh:
                while True:
                    fh.write(b"<!--" + b"x" * 65536)
        except OSError:  # the reader stopped at the cap and closed the pipe
            pass

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    refused(
        cli(tmp_path, "import-btcpp", "pipe.xml"), place="pipe.xml", contains="larger than the cap of 8 MiB"
    )
    writer.join(timeout=5)
    assert not writer.is_alive()


def test_a_fifo_of_a_good_file_imports(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.xml"
    os.mkfifo(fifo)
    threading.Thread(target=lambda: fifo.write_text(OK, encoding="utf-8"), daemon=True).start()
    outcome = cli(tmp_path, "import-btcpp", "pipe.xml")
    assert outcome.code == 0 and "skill: lift" in outcome.out, outcome.describe()


def test_processing_instructions_and_comments_are_ignored(tmp_path: Path) -> None:
    write(tmp_path, XML, '<?xml version="1.0" encoding="UTF-8"?>\n<?groot x?>\n<!-- by hand -->\n' + OK)
    outcome = cli(tmp_path, "import-btcpp", XML, "--out", "t.yaml")
    assert outcome.code == 0, outcome.describe()
    assert "height_mm: 10" in (tmp_path / "t.yaml").read_text(encoding="utf-8")


def test_force_replaces_an_existing_file_and_nothing_else(tmp_path: Path) -> None:
    write(tmp_path, XML, OK)
    write(tmp_path, "t.yaml", "name: old\n")
    assert cli(tmp_path, "import-btcpp", XML, "--out", "t.yaml").code == 2
    assert (tmp_path / "t.yaml").read_text(encoding="utf-8") == "name: old\n"  # refused: kept whole
    outcome = cli(tmp_path, "import-btcpp", XML, "--out", "t.yaml", "--force")
    assert outcome.code == 0, outcome.describe()
    assert "skill: lift" in (tmp_path / "t.yaml").read_text(encoding="utf-8")
    write(tmp_path, "bad.xml", tree("<mpc_grab/>"))
    assert cli(tmp_path, "import-btcpp", "bad.xml", "--out", "t.yaml", "--force").code == 2
    assert "skill: lift" in (tmp_path / "t.yaml").read_text(
        encoding="utf-8"
    )  # a failed import writes nothing


def test_twenty_thousand_elements_import(tmp_path: Path) -> None:
    """A file near the loader's node cap, 19,990 skills in one sequence, imports and is
    validated (2-3 s on a quiet machine: the loader names siblings in linear time; it took
    minutes when that was quadratic). Its speed is not asserted here: a loaded machine may
    take twice as long; the harness's 30 s bound catches a quadratic loader again."""
    write(tmp_path, XML, tree("<Sequence>" + "<home/>" * 19_990 + "</Sequence>"))
    outcome = cli(tmp_path, "import-btcpp", XML, "--out", "t.yaml")
    assert outcome.code == 0 and not outcome.timed_out, outcome.describe()
    assert (tmp_path / "t.yaml").read_text(encoding="utf-8").count("skill: home") == 19_990
