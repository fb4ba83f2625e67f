"""Replay a run record: its summary, a timeline of events, or the tree's state at one moment.

python main.py replay runs/20261213T090000Z-singulation
python main.py replay RUN --at 12.5             # every node's status at 12.5 s of tree time
python main.py replay RUN --kind status,fault   # only these kinds of events
python main.py replay RUN --monitor             # the monitor page with a time slider
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from bt_gripper.engine.records import read_events


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", metavar="RUN_DIR", help="a run record folder (runs/<stamp>-<tree>)")
    parser.add_argument("--at", type=float, metavar="S", help="show every node's status at tree time S")
    parser.add_argument(
        "--kind",
        default="status,fault,refused,safe_stop,end",
        help="comma-separated event kinds for the timeline (status, bb, command, refused, "
        "fault, safe_stop, start, end; 'all' for every kind)",
    )


def _describe(event: dict[str, Any]) -> str:
    kind = event["kind"]
    if kind == "status":
        msg = f"  ({event['msg']})" if event.get("msg") else ""
        return f"{event['node']}: {event['old']} -> {event['new']}{msg}"
    if kind == "bb":
        return f"{event['key']} = {json.dumps(event.get('value'))[:100]}"
    if kind in ("command", "refused"):
        detail = event.get("args") or {k: event.get(k) for k in ("limit", "value", "allowed")}
        return f"{event.get('device')}.{event.get('op')} {json.dumps(detail)[:120]}"
    rest = {k: v for k, v in event.items() if k not in ("tick", "t", "kind")}
    return json.dumps(rest)[:160]


def tree_paths(folder: Path) -> list[str]:
    """Node paths in tree order from the record's resolved tree (empty without tree.yaml)."""
    import yaml

    file = folder / "tree.yaml"
    if not file.is_file():
        return []
    out: list[str] = []

    def walk(node: dict[str, Any], parent: str) -> None:
        ((_kind, body),) = node.items()
        path = f"{parent}/{body['name']}" if parent else str(body["name"])
        out.append(path)
        for key in ("condition", "child"):
            if key in body:
                walk(body[key], path)
        for child in body.get("children", []):
            walk(child, path)

    walk(yaml.safe_load(file.read_text(encoding="utf-8"))["root"], "")
    return out


def state_at(events: list[dict[str, Any]], time_s: float) -> list[tuple[str, str, str]]:
    """(node path, status, last message) of every node seen, as it stood at ``time_s``."""
    status: dict[str, tuple[str, str]] = {}
    for event in events:
        if event["t"] > time_s + 1e-9:
            break
        if event["kind"] == "status":
            status[event["node"]] = (event["new"], event.get("msg", ""))
    return [(path, s, msg) for path, (s, msg) in status.items()]


def run(args: argparse.Namespace, config: dict[str, Any]) -> int:
    folder = Path(args.run)
    if not (folder / "events.jsonl").is_file():
        print(f"{folder}: error: not a run record (no events.jsonl)", file=sys.stderr)
        return 2
    if getattr(args, "monitor", None) is not None:  # the page with a time slider (issue 13)
        from bt_gripper.monitor.replay import serve_replay

        return serve_replay(folder, args, config)
    events = read_events(folder)
    summary_file = folder / "summary.json"
    if summary_file.is_file():
        s = json.loads(summary_file.read_text(encoding="utf-8"))
        print(
            f"{s.get('tree')}: {s.get('outcome')} after {s.get('tree_time_s')} s tree time, "
            f"{s.get('ticks')} ticks" + (f" - {s['reason']}" if s.get("reason") else "")
        )
    else:
        print(f"{folder.name}: no summary (the run did not finish); {len(events)} events")
    if args.at is not None:
        seen = {path: (status, msg) for path, status, msg in state_at(events, args.at)}
        paths = tree_paths(folder) or list(seen)
        print(f"state at {args.at:g} s:")
        for path in paths:
            status, msg = seen.get(path, ("INVALID", ""))
            depth = path.count("/")
            print(f"{'    ' * depth}{path.rsplit('/', 1)[-1]} [{status}]" + (f" -- {msg}" if msg else ""))
        return 0
    kinds = None if args.kind == "all" else set(args.kind.split(","))
    for event in events:
        if kinds is None or event["kind"] in kinds:
            print(f"{event['t']:9.3f} s  tick {event['tick']:>6}  {event['kind']:<9} {_describe(event)}")
    return 0
