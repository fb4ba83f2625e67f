"""Write a JSON Schema of tree files, for editors (the YAML language server).

    python main.py schema --out tree.schema.json
"""

from __future__ import annotations

import argparse
import json

from .. import inputs
from ..compose import registry
from ..engine.config import Config
from ..options import renamed

OPTION_GROUPS = ("config",)
EXIT_CODES = {
    0: "written",
    2: "an error in the configuration or an option, or an --out that cannot be written",
}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --out (formerly --output)."""
    out = parser.add_argument("--out", metavar="FILE",
                              help="write the schema to FILE instead of standard output")
    renamed(parser, out, "--output")


def run(args: argparse.Namespace, cfg: Config) -> int:
    from ..engine.schema import tree_schema

    if args.out:
        inputs.writable_path(args.out, "schema")
    text = json.dumps(tree_schema(registry()), indent=2)
    if args.out:
        inputs.write_output(args.out, text + "\n", "schema")
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0
