"""List the skill catalogue: each skill's parameters, blackboard inputs and outputs, and config settings.

    python main.py skills
    python main.py skills --format markdown > docs/skills.md
"""

from __future__ import annotations

import argparse
import json

from ..compose import registry
from ..engine.config import Config

OPTION_GROUPS = ("config",)
EXIT_CODES = {0: "listed", 2: "an error in the configuration or an option"}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Adds --format."""
    parser.add_argument("--format", choices=("text", "markdown", "json"), default="text",
                        help="text (the default), markdown (docs/skills.md) or json")


def run(args: argparse.Namespace, cfg: Config) -> int:
    from ..engine.registry import catalogue_json, catalogue_markdown, format_manifest

    reg = registry()
    if args.format == "json":
        print(json.dumps(catalogue_json(reg), indent=2))
    elif args.format == "markdown":
        print(catalogue_markdown(reg), end="")
    elif not len(reg):
        print("no skills registered")
    else:
        for m in reg.manifests():
            print("\n".join(format_manifest(m)))
    return 0
