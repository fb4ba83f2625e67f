"""``replay RUN_DIR --monitor``: the monitor page over a run record, with a time slider."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import yaml

from .adapter import tree_model_from_record
from .recording import read_frames, record_snapshots


def load_record(folder: Path, config: dict[str, Any] | None = None) -> Any:
    """The record as the server shows it (tree, per-tick snapshots, tactile frames)."""
    from .state import MonitorData

    summary = {}
    if (folder / "summary.json").is_file():
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    recorded_config = config or {}
    if (folder / "config.yaml").is_file():
        recorded_config = yaml.safe_load((folder / "config.yaml").read_text(encoding="utf-8")) or {}
    resolved = yaml.safe_load((folder / "tree.yaml").read_text(encoding="utf-8"))
    rate_hz = float(summary.get("rate_hz") or resolved.get("rate_hz") or 60.0)
    return MonitorData(
        tree_name=str(resolved.get("name", folder.name)),
        rate_hz=rate_hz,
        nodes=tree_model_from_record(resolved, recorded_config),
        config=recorded_config,
        mode="replay",
        snapshots=record_snapshots(folder, rate_hz),
        frames=read_frames(folder),
        summary={k: summary.get(k) for k in ("outcome", "reason", "ticks", "tree_time_s")},
    )


def serve_replay(folder: Path, args: Any, config: dict[str, Any]) -> int:
    """Serve the record until interrupted; returns the exit status."""
    import sys

    from . import INSTALL_HINT, server_available

    if not server_available():
        print(f"error: --monitor needs starlette, uvicorn and websockets ({INSTALL_HINT})", file=sys.stderr)
        return 2
    if not (folder / "tree.yaml").is_file():
        print(f"{folder}: error: the record has no tree.yaml; the page needs the tree", file=sys.stderr)
        return 2
    from .server import MonitorServer

    server = MonitorServer(
        load_record(folder, config), host=args.monitor_host or "127.0.0.1", port=args.monitor
    )
    try:
        url = server.start()
    except OSError as exc:
        print(f"error: --monitor: {exc}", file=sys.stderr)
        return 2
    print(f"monitor: {url}  (replay of {folder}; Ctrl-C to stop)", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0
