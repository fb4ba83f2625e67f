"""Recorder-side hooks: what a run record holds besides ``events.jsonl`` for plots and replay.

- ``ticks.csv``: one row per tick: tree time, compute time of the tick, overruns so far,
  gripper width, finger extensions and angles (``plot`` and the replay's plots read it);
- ``tactile/``: GelSight frames as JPEG with their contact mask as PNG, decimated to at most
  :data:`FRAME_RATE_HZ` and bounded to :data:`MAX_FRAMES` (the replay's time slider shows
  them), ``tactile/index.csv`` listing them, and ``tactile/reference.png``.

Encoding and the contact measurement happen on a writer thread; the tick thread only appends a
row and, at most 5 times a second, queues a frame reference.
"""

from __future__ import annotations

import csv
import logging
import math
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .adapter import Robot, TickSnapshot, read_events
from .tactile import REFERENCE_KEY, ContactOverlay

log = logging.getLogger(__name__)

FRAME_RATE_HZ = 5.0
MAX_FRAMES = 900  # 3 minutes at 5 Hz, about 20 MB
TICK_COLUMNS = (
    "tick",
    "t",
    "compute_ms",
    "overruns",
    "width_mm",
    "left_mm",
    "right_mm",
    "left_deg",
    "right_deg",
)
FLUSH_EVERY_TICKS = 60


class RecordSink:
    """Writes ``ticks.csv`` and ``tactile/`` into ``run_dir`` from the tick snapshots."""

    def __init__(self, run_dir: Path, config: dict[str, Any]) -> None:
        self.run_dir = run_dir
        self._rows: list[tuple[Any, ...]] = []
        self._fh = open(run_dir / "ticks.csv", "w", encoding="utf-8", newline="")  # noqa: SIM115
        self._csv = csv.writer(self._fh)
        self._csv.writerow(TICK_COLUMNS)
        self._frame_t = -1e9
        self.frames_queued = 0
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=64)
        self._writer = threading.Thread(
            target=self._write_frames, args=(config,), name="tactile-recorder", daemon=True
        )
        self._writer.start()

    def __call__(self, snap: TickSnapshot) -> None:
        r = snap.robot
        self._rows.append(
            (
                snap.tick,
                snap.t,
                snap.compute_s * 1e3,
                snap.overruns,
                r.width_mm,
                r.left_mm,
                r.right_mm,
                r.left_deg,
                r.right_deg,
            )
        )
        if len(self._rows) >= FLUSH_EVERY_TICKS:
            self.flush()
        if (
            snap.frame is not None
            and snap.t - self._frame_t >= 1.0 / FRAME_RATE_HZ - 1e-9
            and self.frames_queued < MAX_FRAMES
        ):
            reference = snap.blackboard.get("/" + REFERENCE_KEY) if snap.blackboard else None
            try:
                self._queue.put_nowait((snap.tick, snap.t, snap.frame, reference))
                self._frame_t = snap.t
                self.frames_queued += 1
            except queue.Full:  # the writer is behind: drop this frame, not the tick's time
                pass

    def flush(self) -> None:
        for row in self._rows:
            self._csv.writerow(_fmt(v) for v in row)
        self._rows.clear()
        self._fh.flush()

    def close(self) -> None:
        self.flush()
        self._fh.close()
        self._queue.put(None)
        self._writer.join(timeout=10)

    def _write_frames(self, config: dict[str, Any]) -> None:
        folder = self.run_dir / "tactile"
        overlay = ContactOverlay(config)
        index = None
        saved_reference = None
        n = 0
        while True:
            item = self._queue.get()
            if item is None:
                break
            tick, t, frame, reference = item
            try:
                if index is None:
                    folder.mkdir(exist_ok=True)
                    fh = open(folder / "index.csv", "w", encoding="utf-8", newline="")  # noqa: SIM115
                    index = csv.writer(fh)
                    index.writerow(("i", "tick", "t", "frame_number", "area_px", "image", "mask"))
                if reference is not None and reference is not saved_reference:
                    cv2.imwrite(str(folder / "reference.png"), np.clip(reference, 0, 255).astype(np.uint8))
                    saved_reference = reference
                overlay.set_reference(reference)
                image = frame.image
                mask, area = overlay.measure(image)
                name = f"{n:05d}"
                cv2.imwrite(str(folder / f"{name}.jpg"), image, [cv2.IMWRITE_JPEG_QUALITY, 85])
                mask_name = ""
                if mask is not None:
                    mask_name = f"{name}_mask.png"
                    cv2.imwrite(str(folder / mask_name), mask)
                index.writerow(
                    (
                        n,
                        tick,
                        f"{t:.6f}",
                        frame.frame_number,
                        "" if area is None else area,
                        f"{name}.jpg",
                        mask_name,
                    )
                )
                fh.flush()
                n += 1
            except Exception as exc:  # recording frames is best effort; the run goes on
                log.warning("tactile recorder: %s", exc)
        if index is not None:
            fh.close()


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.9g}"
    return str(v)


# -- reading a record back -------------------------------------------------------------------
@dataclass
class RecordedFrame:
    tick: int
    t: float
    area_px: int | None
    image: Path
    mask: Path | None


def _num(text: str) -> float:
    return float(text) if text not in ("", None) else float("nan")


def read_ticks(run_dir: Path) -> list[dict[str, float]]:
    """The rows of ``ticks.csv`` (empty when the record has none)."""
    path = run_dir / "ticks.csv"
    if not path.is_file():
        return []
    with open(path, encoding="utf-8", newline="") as fh:
        return [{k: _num(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def read_frames(run_dir: Path) -> list[RecordedFrame]:
    path = run_dir / "tactile" / "index.csv"
    if not path.is_file():
        return []
    out = []
    with open(path, encoding="utf-8", newline="") as fh:
        for row in csv.DictReader(fh):
            out.append(
                RecordedFrame(
                    int(row["tick"]),
                    float(row["t"]),
                    int(row["area_px"]) if row.get("area_px") else None,
                    run_dir / "tactile" / row["image"],
                    run_dir / "tactile" / row["mask"] if row.get("mask") else None,
                )
            )
    return out


def record_snapshots(run_dir: Path, rate_hz: float) -> list[TickSnapshot]:
    """One snapshot per recorded tick (events grouped by tick, readings from ``ticks.csv``)."""
    events = read_events(run_dir)
    by_tick: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        try:
            by_tick.setdefault(int(e.get("tick", 0)), []).append(e)
        except (TypeError, ValueError):
            continue
    rows = {int(r["tick"]): r for r in read_ticks(run_dir) if math.isfinite(r.get("tick", math.nan))}
    last = max([*by_tick, *rows], default=-1)
    dt = 1.0 / rate_hz
    out = []
    for tick in range(last + 1):
        row = rows.get(tick)
        evs = by_tick.get(tick, [])
        if row is not None:
            t, compute = row["t"], row["compute_ms"] / 1e3
            robot = Robot(row["width_mm"], row["left_mm"], row["right_mm"], row["left_deg"], row["right_deg"])
            overruns = int(row["overruns"]) if math.isfinite(row["overruns"]) else 0
        else:
            t = float(evs[0]["t"]) if evs and "t" in evs[0] else tick * dt
            compute, robot, overruns = None, Robot(), 0
        out.append(TickSnapshot(tick, t, compute, overruns, None, None, None, evs, robot))  # type: ignore[arg-type]
    return out
