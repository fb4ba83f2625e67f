"""The command line: ``python main.py --tree TREE`` and the commands of TREE_FORMAT.md section 6.

Exit status: 0 the tree succeeded; 1 it failed; 2 bad input (tree, config, arguments);
3 a device fault or safety stop; 130 interrupted.

Commands besides run, validate, show, skills and schema live in ``bt_gripper/commands/`` (one
module each with ``configure_parser`` and ``run``) and are imported only when used, so that
``validate`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import os
import pkgutil
import shutil
import sys
from pathlib import Path
from typing import Any

from . import commands as _commands_pkg
from . import inputs
from .engine.config import Config, load_config
from .engine.runner import EXIT_DEVICE, EXIT_FAILURE, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_SUCCESS
from .errors import InputError

log = logging.getLogger("bt_gripper")

BUILTIN = ("run", "validate", "show", "skills", "schema")
_CHECKS_REGISTERED: list[bool] = []


def _extension_commands() -> dict[str, str]:
    """Command name -> module name of ``bt_gripper/commands/*`` (without importing them)."""
    return {
        info.name.replace("_", "-"): info.name
        for info in pkgutil.iter_modules(_commands_pkg.__path__)
        if not info.name.startswith("_")
    }


class Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (``main.py tactile: error: argument --x: ...``),
    exit status 2, and the hint to ``--help`` instead of the usage text."""

    def error(self, message: str) -> Any:  # argparse's hook; never returns
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive_seconds(text: str) -> float:
    """A finite duration > 0 (argparse turns the ValueError into a usage error, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got '{text}'") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got '{text}'")
    return value


def _common(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("common options")
    g.add_argument(
        "--config",
        action="append",
        default=[],
        metavar="FILE",
        help="config file (repeatable, merged in order; default configs/default.yaml)",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="sets",
        help="override a config value, e.g. --set rate_hz=30 (repeatable)",
    )
    g.add_argument("--seed", type=int, help="seed of the simulated cell")
    g.add_argument("--object", help="object of the simulated cell (sim.object)")
    g.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND@SECONDS",
        help="inject a fault in the simulated cell: KIND@SECONDS or KIND~PROBABILITY_PER_S",
    )
    g.add_argument("--record", metavar="DIR", help="write the run record into DIR")
    g.add_argument("--no-record", action="store_true", help="write no run record")
    g.add_argument(
        "--max-seconds", type=_positive_seconds, metavar="S", help="stop after S seconds of tree time (> 0)"
    )
    g.add_argument(
        "--realtime", action="store_true", help="tick on the wall clock even in the simulated cell"
    )
    g.add_argument(
        "--step", action="store_true", help="tick interactively: Enter = one tick, c = continue, q = halt"
    )
    g.add_argument(
        "--monitor", nargs="?", type=int, const=8765, metavar="PORT",
        help="serve a live page of the run on 127.0.0.1:PORT (default 8765; 0: any free port)",
    )
    g.add_argument(
        "--monitor-host", metavar="ADDR",
        help="bind the monitor here instead of 127.0.0.1 (the printed URL carries the run's token; "
        "off loopback the page's stream needs it too)"
    )
    g.add_argument("-v", "--verbose", action="count", default=0, help="more log output")


def _parser(command: str) -> argparse.ArgumentParser:
    prog = "main.py" if command == "run" else f"main.py {command}"
    p = Parser(prog=prog, description=_DESCRIPTIONS.get(command, ""))
    if command == "run":
        p.add_argument("--tree", required=True, help="tree file: a name in trees/ or a path")
        p.epilog = (
            "commands: " + ", ".join([*BUILTIN[1:], *_extension_commands()]) + " (main.py COMMAND --help)"
        )
    elif command == "validate":
        p.add_argument("trees", nargs="+", metavar="TREE", help="tree files to check")
    elif command == "show":
        p.add_argument("tree", metavar="TREE")
        p.add_argument(
            "--format", choices=("ascii", "unicode", "dot", "png", "svg", "btcpp"), default="unicode"
        )
        p.add_argument(
            "--output",
            metavar="FILE",
            help="where the rendering goes: dot and btcpp to standard output unless given; png and "
            "svg to FILE (default: TREE_NAME.FORMAT in the working folder)",
        )
    elif command == "skills":
        p.add_argument("--format", choices=("text", "markdown", "json"), default="text")
    elif command == "schema":
        p.add_argument("--output", metavar="FILE", help="write the schema to FILE instead of stdout")
    _common(p)
    return p


_DESCRIPTIONS = {
    "run": "Run a behaviour tree on the configured backend (the simulated cell by default).",
    "validate": "Check tree files against the tree language and the skill manifests.",
    "show": "Print a tree (text with statuses) or render it with Graphviz (dot, png, svg).",
    "skills": "List the skill catalogue from the skills' manifests.",
    "schema": "Print a JSON Schema of tree files for editors (YAML language server).",
}


def _register_section_checks() -> None:
    """Checks of the config sections other layers own (cheap; the only file read is a depth
    calibration), run by load_config."""
    from bt_gripper.control.mpc_config import MpcConfig
    from bt_gripper.control.rub import RubConfig
    from bt_gripper.perception.config import TactileConfig
    from drivers.real import check_config as check_real

    from .engine.config import register_section_check

    def parsed(data: dict[str, Any]) -> list[tuple[str, str]]:
        for parse in (MpcConfig.from_config, TactileConfig.from_config, RubConfig.from_config):
            parse(data)  # raises ConfigFieldError(key, message), reported located
        return _calibration_problems(TactileConfig.from_config(data), data.get("backend", "sim"))

    register_section_check(parsed, ("mpc", "tactile", "rub"))
    register_section_check(check_real, ("real",))
    # Read when the robot is built (drivers) or a skill starts: owned, checked there.
    register_section_check(lambda data: [], ("limits", "poses", "sim", "objects", "media", "skills"))


def _calibration_problems(tactile: Any, backend: Any) -> list[tuple[str, str]]:
    """``method: depth``'s calibration file, read now: a bad one fails before a device moves
    (a skill reads it again when it starts; the file is small). The shipped tables belong to
    one sensor each: the real Mini's (``default``) reads the simulated sensor's frames wrong
    (depth about 0.6 of the truth, contact centres 20-40 px off), and the other way round."""
    name = tactile.contact.calibration
    if tactile.contact.method != "depth" or not name:
        return []
    key = "tactile.contact.calibration"
    if backend == "sim" and name == "default":
        return [(key, "'default' is the real GelSight Mini's table; the simulated cell's sensor "
                      "shades slopes with its own lights: use calibration: sim")]
    if backend == "real" and name == "sim":
        return [(key, "'sim' is the simulated sensor's table; the real cell needs its sensor's "
                      "own (calibrate-tactile, docs/tactile.md) or 'default', the shipped Mini table")]
    from .tactile_files import check_calibration

    try:
        check_calibration(name, tactile.mm_per_px)
    except ValueError as exc:
        return [(key, str(exc))]
    return []


def _register_skill_settings_check() -> None:
    """``skills.*`` of the config, checked against the settings the skills' manifests declare."""
    from .engine.config import register_section_check

    def skill_settings(data: dict[str, Any]) -> list[tuple[str, str]]:
        from .engine.registry import builtin_registry, skill_settings_problems

        return skill_settings_problems(builtin_registry(), data)

    register_section_check(skill_settings)


def register_config_checks() -> None:
    """Register, once, the checks of the config sections the other layers own."""
    if not _CHECKS_REGISTERED:
        _register_section_checks()
        _register_skill_settings_check()
        _CHECKS_REGISTERED.append(True)


def _load_config(args: argparse.Namespace) -> Config:
    register_config_checks()
    overrides: dict[str, Any] = {}
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.object is not None:
        overrides["sim.object"] = args.object
    cfg = load_config(args.config or None, args.sets, overrides)
    inputs.configure(cfg.data.get("inputs"))  # the caps of every file and count read from here on
    if args.fault:
        from drivers.sim.faults import parse_fault_arg

        faults = list(cfg.data.get("faults") or [])
        for text in args.fault:
            try:
                faults.append(parse_fault_arg(text))
            except ValueError as exc:
                raise InputError.at("--fault", f"--fault {text}: {exc}") from None
        cfg.data["faults"] = faults
    return cfg


def _loader(cfg: Config) -> Any:
    from .engine.loader import TreeLoader
    from .engine.registry import builtin_registry

    # The command line refuses reads of keys no earlier node writes (a tree run from here has
    # nobody else to fill the blackboard) and prints the warnings of keys written in some branches.
    return TreeLoader(
        builtin_registry(), cfg.data, strict_dataflow=True, on_warning=lambda w: print(w, file=sys.stderr)
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``main.py``, ``python -m bt_gripper`` and ``bt-gripper``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    extensions = _extension_commands()
    command = argv[0] if argv and (argv[0] in BUILTIN or argv[0] in extensions) else "run"
    rest = argv[1:] if argv and argv[0] == command else argv
    if command in extensions:
        module = importlib.import_module(f"{_commands_pkg.__name__}.{extensions[command]}")
        parser = Parser(
            prog=f"main.py {command}", description=(module.__doc__ or "").split("\n")[0]
        )
        module.configure_parser(parser)
        _common(parser)
    else:
        module = None
        parser = _parser(command)
    args = parser.parse_args(rest)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        cfg = _load_config(args)
        if module is not None:
            return int(module.run(args, cfg.data))
        return int(_BUILTIN_RUN[command](args, cfg))
    except InputError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return _reader_went_away()


def _reader_went_away() -> int:
    """``main.py skills | head``: the reader closed the pipe; stop quietly, as other tools do."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's final flush must not fail again
    except (OSError, ValueError):
        pass
    return EXIT_SUCCESS


# -- commands ------------------------------------------------------------------------------
def cmd_validate(args: argparse.Namespace, cfg: Config) -> int:
    loader_errors = 0
    for name in args.trees:
        try:
            tree = _loader(cfg).load(name)
        except InputError as exc:
            print(exc, file=sys.stderr)
            loader_errors += len(exc.diagnostics)
            continue
        n = sum(1 for _ in tree.iter_nodes())
        print(f"ok: {tree.file} ({tree.name}: {n} nodes, {len(tree.files)} file(s))")
    if loader_errors:
        print(f"{loader_errors} error(s)", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_SUCCESS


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


def cmd_show(args: argparse.Namespace, cfg: Config) -> int:
    import py_trees

    if args.output and args.format not in ("ascii", "unicode"):  # a bad place fails before any work
        inputs.writable_path(args.output, "BT.CPP XML file" if args.format == "btcpp" else "rendering")
    if args.format == "btcpp":  # BehaviorTree.CPP v4 XML for Groot2 (bt_gripper/btcpp.py)
        from .btcpp import write_btcpp

        return write_btcpp(args, lambda: _loader(cfg))
    tree = _loader(cfg).load(args.tree)
    if args.format in ("ascii", "unicode"):
        symbols = text_symbols(args.format == "ascii")
        print(py_trees.display._generate_text_tree(tree.root, show_status=True, symbols=symbols))
        print(show_legend(symbols))
        return EXIT_SUCCESS
    try:
        import pydot  # noqa: F401
    except ImportError:
        print(
            "error: dot/png/svg output needs the Python package 'pydot' (pip install pydot)", file=sys.stderr
        )
        return EXIT_INPUT
    graph = _dot_graph(tree.root, tree.name)
    if args.format == "dot":
        if args.output:
            inputs.write_output(args.output, graph.to_string(), "graph")
            print(f"wrote {args.output}")
        else:
            print(graph.to_string())
        return EXIT_SUCCESS
    out = Path(args.output or f"{tree.name}.{args.format}")
    if shutil.which("dot") is None:
        print(
            f"error: {args.format} output needs Graphviz's 'dot' program, which is not installed "
            "(Debian/Ubuntu: apt-get install graphviz); --format dot works without it",
            file=sys.stderr,
        )
        return EXIT_INPUT
    inputs.write_output(out, graph.create(format=args.format), "rendering")
    print(f"wrote {out}")
    return EXIT_SUCCESS


def cmd_skills(args: argparse.Namespace, cfg: Config) -> int:
    from .engine.registry import builtin_registry, catalogue_json, catalogue_markdown, format_manifest

    reg = builtin_registry()
    if args.format == "json":
        print(json.dumps(catalogue_json(reg), indent=2))
        return EXIT_SUCCESS
    if args.format == "markdown":
        print(catalogue_markdown(reg), end="")
        return EXIT_SUCCESS
    if not len(reg):
        print("no skills registered")
        return EXIT_SUCCESS
    for m in reg.manifests():
        print("\n".join(format_manifest(m)))
    return EXIT_SUCCESS


def cmd_schema(args: argparse.Namespace, cfg: Config) -> int:
    from .engine.registry import builtin_registry
    from .engine.schema import tree_schema

    if args.output:
        inputs.writable_path(args.output, "schema")
    text = json.dumps(tree_schema(builtin_registry()), indent=2)
    if args.output:
        inputs.write_output(args.output, text + "\n", "schema")
        print(f"wrote {args.output}")
    else:
        print(text)
    return EXIT_SUCCESS


def _check_record_dir(value: str) -> None:
    """``--record DIR`` must name a folder that exists or can be made (a probe folder is made
    and removed), so that a bad place is an input error before anything connects."""
    import tempfile

    where = f"--record {value}"
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise InputError.at(where, f"'{value}' is a file, not a folder for the run record")
    ancestor = path if path.exists() else next((p for p in path.absolute().parents if p.exists()), Path("/"))
    if not ancestor.is_dir():
        raise InputError.at(where, f"'{ancestor}' is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".bt-gripper-probe-", dir=ancestor))
    except OSError as exc:
        reason = exc.strerror or str(exc)
        message = f"cannot create the run record under '{ancestor}': {reason}"
        raise InputError.at(where, message) from None


def cmd_run(args: argparse.Namespace, cfg: Config) -> int:
    from .app import run_tree

    if args.record and not args.no_record:
        _check_record_dir(args.record)
    return run_tree(args, cfg)


_BUILTIN_RUN = {
    "run": cmd_run,
    "validate": cmd_validate,
    "show": cmd_show,
    "skills": cmd_skills,
    "schema": cmd_schema,
}

__all__ = ["EXIT_DEVICE", "EXIT_FAILURE", "main"]
