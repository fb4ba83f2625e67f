"""Convert BehaviorTree.CPP v4 XML (e.g. edited in Groot2) to a tree file.

python main.py import-btcpp FILE.xml --out trees/my_tree.yaml

The XML uses our skill names and node kinds, or BT.CPP's equivalents (see ``bt_gripper.btcpp``);
what ``show TREE --format btcpp`` writes imports back to an equivalent tree. Unknown nodes,
ports and values are reported as FILE:line:col errors (exit status 2). The written tree is
validated like any other.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_gripper.errors import Diagnostic, InputError


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("xml", metavar="FILE.xml", help="BehaviorTree.CPP v4 XML")
    parser.add_argument("--out", metavar="TREE.yaml", help="where the tree goes (default: stdout)")


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    from bt_gripper.btcpp import dump_yaml, import_xml
    from bt_gripper.engine.loader import TreeLoader
    from bt_gripper.engine.registry import builtin_registry

    path = Path(args.xml)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([Diagnostic(str(path), 1, 1, f"cannot read: {exc.strerror or exc}")]) from None
    registry = builtin_registry()
    tree = import_xml(text, str(path), registry)
    yaml_text = f"# imported from {path.name} (BehaviorTree.CPP v4 XML)\n" + dump_yaml(tree)
    base = Path(args.out).resolve().parent if args.out else path.resolve().parent
    TreeLoader(registry, config).load_text(yaml_text, args.out or "<imported>", base_dir=base)  # validate
    if args.out:
        Path(args.out).write_text(yaml_text, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(yaml_text)
    return 0
