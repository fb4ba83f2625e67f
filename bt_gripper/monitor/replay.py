"""``replay RUN_DIR --monitor``: the monitor page over a run record, with a time slider."""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Any

from ..engine.records import RunRecord, read_record
from ..errors import InputError
from .adapter import NodeInfo, tree_model_from_record
from .recording import frames_and_note, read_tick_table, record_snapshots


def record_nodes(record: RunRecord) -> list[NodeInfo]:
    """The tree's nodes of a record (none without a readable tree.yaml)."""
    if record.tree is None:
        return []
    return tree_model_from_record(record.tree)


def load_record(folder: Path, config: dict[str, Any] | None = None, record: RunRecord | None = None) -> Any:
    """The record as the server shows it (tree, per-tick snapshots, tactile frames); damaged
    files are skipped with a warning line each on standard error."""
    from .state import MonitorData

    record = record or read_record(folder)
    frames, frames_note = frames_and_note(folder)
    table = read_tick_table(folder)
    for note in [*record.notes, table.note() if table else None, frames_note]:
        if note:
            print(note, file=sys.stderr)
    rate_hz = record.rate_hz or 60.0
    return MonitorData(
        tree_name=record.tree_name,
        rate_hz=rate_hz,
        nodes=record_nodes(record),
        config=record.config or config or {},
        mode="replay",
        snapshots=record_snapshots(folder, rate_hz, record.events, table),
        frames=frames,
        summary={k: record.summary.get(k) for k in ("outcome", "reason", "ticks", "tree_time_s")},
    )


def serve_replay(folder: Path, args: Any, config: dict[str, Any]) -> int:
    """Serve the record until interrupted; returns the exit status."""
    from . import INSTALL_HINT, server_available

    if not server_available():
        print(f"--monitor: error: the monitor needs starlette, uvicorn and websockets ({INSTALL_HINT})",
              file=sys.stderr)
        return 2
    record = read_record(folder)
    if record.tree is None:
        place = str(folder / "tree.yaml")
        why = next((n.split(": warning: ", 1)[1] for n in record.notes if place in n), "broken")
        raise InputError.at(place, f"the page needs the resolved tree: {why.split(';')[0]}")
    from .server import MonitorServer

    server = MonitorServer(
        load_record(folder, config, record), host=args.monitor_host or "127.0.0.1", port=args.monitor
    )
    try:
        url = server.start()
    except OSError as exc:
        print(f"{getattr(exc, 'option', '--monitor')}: error: {exc}", file=sys.stderr)
        return 2
    print(f"monitor: {url}  (replay of {folder}; Ctrl-C to stop)", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0
