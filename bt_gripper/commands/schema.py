"""Write a JSON Schema of tree files or of config files, for editors (the YAML language server).

    python main.py schema --out docs/tree.schema.json
    python main.py schema --what config --out docs/config.schema.json
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from .. import inputs
from ..compose import registry
from ..engine.config import Config
from ..options import renamed

OPTION_GROUPS = ("config",)
EXIT_CODES = {
    0: "written",
    2: "an error in the configuration or an option, or an --out that cannot be written",
}
WHAT = ("tree", "config")


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --what and --out (formerly --output)."""
    parser.add_argument("--what", choices=WHAT, default="tree",
                        help="tree: of tree files (docs/tree.schema.json, the default); config: of config "
                        "files layered over configs/default.yaml, with this configuration's values as the "
                        "defaults (docs/config.schema.json)")
    out = parser.add_argument("--out", metavar="FILE",
                              help="write the schema to FILE instead of standard output")
    renamed(parser, out, "--output")


def run(args: argparse.Namespace, cfg: Config) -> int:
    if args.out:
        inputs.writable_path(args.out, "schema")
    text = json.dumps(_schema(args.what, cfg), indent=2)
    if args.out:
        inputs.write_output(args.out, text + "\n", "schema")
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def _schema(what: str, cfg: Config) -> dict[str, Any]:
    if what == "config":
        from ..config_docs import config_schema

        return config_schema(cfg)
    from ..engine.schema import tree_schema

    return tree_schema(registry())
