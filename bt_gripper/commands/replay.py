"""Replay a run record: its summary, a timeline of events, or the tree's state at one moment.

python main.py replay runs/20261213T090000Z-singulation
python main.py replay RUN --at 12.5             # every node's status at 12.5 s of tree time
python main.py replay RUN --kind status,fault   # only these kinds of events
python main.py replay RUN --monitor             # the monitor page with a time slider

A record of a run that crashed or was killed reads too: a last line cut short, garbage lines,
a missing or broken summary.json or tree.yaml are skipped with one warning line each.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from bt_gripper.engine.config import Config
from bt_gripper.engine.records import EVENT_KINDS, check_record_folder, read_record
from bt_gripper.inputs import number_option, printable

DEFAULT_KINDS = "status,fault,refused,safe_stop,end"
OPTION_GROUPS = ("config", "monitor")  # --monitor: the page with a time slider
EXIT_CODES = {
    0: "shown (with --monitor: the page was served until Ctrl-C)",
    2: "bad input (no run record there)",
}


def event_kinds(text: str) -> frozenset[str] | None:
    """``--kind``: 'all' (None) or a comma-separated list of known event kinds."""
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    if kinds == ["all"]:
        return None
    unknown = [k for k in kinds if k not in EVENT_KINDS]
    if unknown or not kinds:
        shown = f"unknown kind '{unknown[0]}'" if unknown else f"no kind in '{text}'"
        shown = printable(shown, 80)
        raise argparse.ArgumentTypeError(f"{shown}; expected 'all' or some of {','.join(EVENT_KINDS)}")
    return frozenset(kinds)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run record folder (runs/<stamp>-<tree>)")
    parser.add_argument("--at", type=number_option(ge=0.0), metavar="S",
                        help="show every node's status at tree time S (>= 0)")
    parser.add_argument(
        "--kind",
        type=event_kinds,
        default=DEFAULT_KINDS,
        help=f"comma-separated event kinds for the timeline ({', '.join(EVENT_KINDS)}; 'all' for every "
        f"kind; default {DEFAULT_KINDS})",
    )


def _describe(event: dict[str, Any]) -> str:
    kind = event["kind"]
    if kind == "status":
        msg = f"  ({event['msg']})" if event.get("msg") else ""
        return f"{event['node']}: {event.get('old')} -> {event['new']}{msg}"
    if kind == "bb":
        return f"{event.get('key')} = {json.dumps(event.get('value'))[:100]}"
    if kind in ("command", "refused"):
        detail = event.get("args") or {k: event.get(k) for k in ("limit", "value", "allowed")}
        return f"{event.get('device')}.{event.get('op')} {json.dumps(detail)[:120]}"
    rest = {k: v for k, v in event.items() if k not in ("tick", "t", "kind")}
    return json.dumps(rest)[:160]


def state_at(events: list[dict[str, Any]], time_s: float) -> list[tuple[str, str, str]]:
    """(node path, status, last message) of every node seen, as it stood at ``time_s``."""
    status: dict[str, tuple[str, str]] = {}
    for event in events:
        if event["t"] > time_s + 1e-9:
            break
        if event["kind"] == "status":
            status[event["node"]] = (event["new"], str(event.get("msg") or ""))
    return [(path, s, msg) for path, (s, msg) in status.items()]


def _shown(line: str, max_chars: int = 400) -> str:
    """``line`` for the terminal: control characters from a record escaped (the check first:
    a long timeline is mostly plain text)."""
    return line[:max_chars] if line.isprintable() else printable(line, max_chars)


def _summary_line(folder: Path, summary: dict[str, Any], events: int) -> str:
    if not summary:
        return f"{folder.name}: no summary (the run did not finish); {events} events"
    s = {k: summary.get(k, "?") for k in ("tree", "outcome", "tree_time_s", "ticks")}
    reason = f" - {summary['reason']}" if summary.get("reason") else ""
    return f"{s['tree']}: {s['outcome']} after {s['tree_time_s']} s tree time, {s['ticks']} ticks{reason}"


def run(args: argparse.Namespace, cfg: Config) -> int:
    folder = Path(args.run)
    check_record_folder(folder)
    if getattr(args, "monitor", None) is not None:  # the page with a time slider (issue 13)
        from bt_gripper.monitor.replay import serve_replay

        return serve_replay(folder, args, cfg.data)
    from bt_gripper.monitor.recording import frames_and_note

    record = read_record(folder)
    frames, frames_note = frames_and_note(folder)
    record.warn()
    if frames_note:
        print(frames_note, file=sys.stderr)
    events = record.events
    print(_shown(_summary_line(folder, record.summary, len(events))))
    if frames:
        print(f"tactile: {len(frames)} frame(s) saved, {frames[0].t:.2f}-{frames[-1].t:.2f} s")
    if args.at is not None:
        from bt_gripper.monitor.replay import record_nodes

        seen = {path: (status, msg) for path, status, msg in state_at(events, args.at)}
        paths = [n.path for n in record_nodes(record)] or list(seen)
        print(f"state at {args.at:g} s:")
        for path in paths:
            status, msg = seen.get(path, ("INVALID", ""))
            line = f"{'    ' * path.count('/')}{path.rsplit('/', 1)[-1]} [{status}]"
            print(_shown(line + (f" -- {msg}" if msg else "")))
        return 0
    for event in events:
        if args.kind is None or event["kind"] in args.kind:
            line = f"{event['t']:9.3f} s  tick {event['tick']:>6}  {event['kind']:<9} {_describe(event)}"
            print(_shown(line))
    return 0
