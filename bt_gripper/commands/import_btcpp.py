"""Convert BehaviorTree.CPP v4 XML (e.g. edited in Groot2) to a tree file.

python main.py import-btcpp FILE.xml --out trees/my_tree.yaml [--force]

The XML uses our skill names and node kinds, or BT.CPP's equivalents (see ``bt_gripper.btcpp``);
what ``show TREE --format btcpp`` writes imports back to an equivalent tree. The file is UTF-8
(as BehaviorTree.CPP reads it) and bounded before and while it is parsed (``inputs.xml_mib``,
``inputs.xml_elements``, ``inputs.nesting``, ``inputs.xml_attribute_kib``). The written tree is
validated like any other; every error, the tree's too, is reported as ``FILE.xml:line:col``
(exit status 2). An existing ``--out`` file is replaced only with ``--force``, and never by the
input itself.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bt_gripper import inputs
from bt_gripper.engine.config import Config
from bt_gripper.errors import InputError

OPTION_GROUPS = ("config",)
EXIT_CODES = {0: "converted", 2: "bad input (the XML, the tree it makes, an --out that cannot be written)"}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("xml", metavar="FILE.xml", help="BehaviorTree.CPP v4 XML")
    parser.add_argument("--out", metavar="TREE.yaml", help="where the tree goes (default: stdout)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


def _output(xml: Path, out: Path, force: bool) -> Path:
    """``out``, checked before any work: writable, not the input, not an existing file unless
    ``force``."""
    from bt_gripper.btcpp import same_file

    if same_file(out, xml):
        raise InputError.at(
            str(out), "--out is the input file; the tree would replace the XML (give another path)"
        )
    inputs.writable_path(out, "YAML tree")
    if out.is_file() and not force:
        raise InputError.at(str(out), "the file exists; add --force to replace it")
    return out


def run(args: argparse.Namespace, cfg: Config) -> int:
    from bt_gripper.btcpp import imported_tree
    from bt_gripper.compose import registry

    xml = Path(args.xml)
    out = _output(xml, Path(args.out), args.force) if args.out else None
    data = inputs.read_bytes(xml, what="BT.CPP XML file", cap="xml_mib")
    base = (out if out is not None else xml).resolve().parent  # where file subtrees are found
    yaml_text = imported_tree(data, str(xml), registry(), cfg.data, base)
    if out is not None:
        inputs.write_output(out, yaml_text, "YAML tree")
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(yaml_text)
    return 0
