"""Check tree files against the tree language, the node catalogue and the configuration.

    python main.py validate trees/*.yaml
    python main.py validate --tree singulation.yaml --config mine.yaml

Every error of every file is printed, located (``FILE:LINE:COL: error: ...``), then their count.
"""

from __future__ import annotations

import argparse
import sys

from ..compose import tree_loader
from ..engine.config import Config
from ..errors import InputError

OPTION_GROUPS = ("config",)
EXIT_CODES = {0: "every tree is valid", 2: "an error in a tree, the configuration or an option"}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds the trees: TREE... and, as a run names its tree, --tree TREE (both repeatable)."""
    parser.add_argument("trees", nargs="*", metavar="TREE",
                        help="tree files to check: names in trees/ or paths")
    parser.add_argument("--tree", action="append", default=[], dest="tree_options", metavar="TREE",
                        help="one more tree to check, written as a run names it (repeatable)")


def run(args: argparse.Namespace, cfg: Config) -> int:
    names = [*args.trees, *args.tree_options]
    if not names:
        raise InputError.at("main.py validate", "no tree to check: give TREE... or --tree TREE")
    errors = 0
    for name in names:
        try:
            tree = tree_loader(cfg.data, settings=cfg.settings, command_line=True).load(name)
        except InputError as exc:
            print(exc, file=sys.stderr)
            errors += len(exc.diagnostics)
            continue
        n = sum(1 for _ in tree.iter_nodes())
        print(f"ok: {tree.file} ({tree.name}: {n} nodes, {len(tree.files)} file(s))")
    if errors:
        print(f"{errors} error(s)", file=sys.stderr)
        return 2
    return 0
