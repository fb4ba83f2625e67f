"""Print a tree with its statuses and a legend, or render it: Graphviz (dot, png, svg) or BT.CPP XML.

    python main.py show singulation --format ascii
    python main.py show --tree singulation --format svg --out singulation.svg
    python main.py show singulation --format btcpp --out singulation.xml   # for Groot2

The text formats go to standard output; dot and btcpp too unless --out names a file; png and
svg to --out (default: TREE_NAME.FORMAT in the working folder).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any

from .. import inputs
from ..compose import tree_loader
from ..engine.config import Config
from ..options import renamed

OPTION_GROUPS = ("config",)
EXIT_CODES = {0: "shown", 2: "an error in the tree, the configuration or an option, or a missing Graphviz"}
FORMATS = ("ascii", "unicode", "dot", "png", "svg", "btcpp")


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds the tree (TREE or --tree TREE), --format and --out (formerly --output)."""
    tree = parser.add_mutually_exclusive_group(required=True)
    tree.add_argument("tree_file", nargs="?", metavar="TREE", help="the tree: a name in trees/ or a path")
    tree.add_argument("--tree", metavar="TREE", help="the tree, written as a run names it")
    parser.add_argument("--format", choices=FORMATS, default="unicode",
                        help="text with statuses (ascii, unicode: the default), Graphviz (dot, png, svg) "
                        "or BehaviorTree.CPP v4 XML (btcpp)")
    out = parser.add_argument("--out", metavar="FILE",
                              help="where the rendering goes: dot and btcpp to standard output unless "
                              "given; png and svg to FILE (default: TREE_NAME.FORMAT in the working folder)")
    renamed(parser, out, "--output")


_LEGEND = (
    ("sequence_with_memory", "sequence"),
    ("sequence_without_memory", "reactive sequence"),
    ("selector_with_memory", "selector"),
    ("selector_without_memory", "reactive selector"),
    ("parallel", "parallel"),
    ("decorator", "decorator"),
    ("behaviour", "leaf (skill, check, set, wait)"),
)
_STATUS_WORDS = (("SUCCESS", "success"), ("FAILURE", "failure"), ("RUNNING", "running"),
                 ("INVALID", "not run yet"))


def text_symbols(ascii_: bool) -> dict[Any, str]:
    """py_trees' text symbols, with the reactive composites in round brackets: py_trees draws
    them ``[-]`` and ``[o]``, which are also how it marks a node not run yet and a success."""
    import py_trees

    symbols = dict(py_trees.display.ascii_symbols if ascii_ else py_trees.display.unicode_symbols)
    symbols["sequence_without_memory"] = "(-)"
    symbols["selector_without_memory"] = "(o)"
    return symbols


def show_legend(symbols: dict[Any, str]) -> str:
    """What each symbol of a text rendering means (one symbol, one meaning)."""
    import py_trees

    kinds = ", ".join(f"{symbols[key]} {words}" for key, words in _LEGEND)
    states = ", ".join(f"[{symbols[py_trees.common.Status[s]]}] {w}" for s, w in _STATUS_WORDS)
    return f"legend: {kinds}; status: {states}"


def _dot_graph(root: Any, name: str) -> Any:
    """py_trees' Graphviz graph of the tree with a font every Graphviz has and labels in plain
    text: py_trees marks memory with a circled M, which Times (its default font) lacks."""
    import py_trees

    graph = py_trees.display.dot_tree(root, collapse_decorators=False)
    graph.set_name(name)  # `digraph singulation {`: tree names are valid DOT identifiers
    memory = py_trees.display.unicode_symbols["memory"]
    for attrs in (graph.get_graph_defaults(), graph.get_node_defaults(), graph.get_edge_defaults()):
        for entry in attrs:
            entry["fontname"] = "sans-serif"
    for node in graph.get_nodes():
        label = node.get("label")
        if label and memory in label:
            node.set("label", '"' + label.strip('"').replace(memory, "").strip() + '\\n(with memory)"')
    return graph


def run(args: argparse.Namespace, cfg: Config) -> int:
    import py_trees

    args.tree = args.tree or args.tree_file

    def loader() -> Any:
        return tree_loader(cfg.data, settings=cfg.settings, command_line=True)

    if args.out and args.format not in ("ascii", "unicode"):  # a bad place fails before any work
        inputs.writable_path(args.out, "BT.CPP XML file" if args.format == "btcpp" else "rendering")
    if args.format == "btcpp":  # BehaviorTree.CPP v4 XML for Groot2 (bt_gripper/btcpp.py)
        from ..btcpp import write_btcpp

        return write_btcpp(args, loader)
    tree = loader().load(args.tree)
    if args.format in ("ascii", "unicode"):
        symbols = text_symbols(args.format == "ascii")
        print(py_trees.display._generate_text_tree(tree.root, show_status=True, symbols=symbols))
        print(show_legend(symbols))
        return 0
    try:
        import pydot  # noqa: F401
    except ImportError:
        print("error: dot/png/svg output needs the Python package 'pydot' (pip install pydot)",
              file=sys.stderr)
        return 2
    graph = _dot_graph(tree.root, tree.name)
    if args.format == "dot":
        if args.out:
            inputs.write_output(args.out, graph.to_string(), "graph")
            print(f"wrote {args.out}")
        else:
            print(graph.to_string())
        return 0
    out = Path(args.out or f"{tree.name}.{args.format}")
    if shutil.which("dot") is None:
        print(
            f"error: {args.format} output needs Graphviz's 'dot' program, which is not installed "
            "(Debian/Ubuntu: apt-get install graphviz); --format dot works without it",
            file=sys.stderr,
        )
        return 2
    inputs.write_output(out, graph.create(format=args.format), "rendering")
    print(f"wrote {out}")
    return 0
