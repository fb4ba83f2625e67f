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
ROBOT_COLUMNS = TICK_COLUMNS[4:]  # the readings of Robot, in its order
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
CHUNK_BYTES = 1 << 20  # ticks.csv is parsed a megabyte of lines at a time, into float arrays


@dataclass
class TickTable:
    """``ticks.csv`` as float columns (NaN where a cell is empty or not finite).

    ``skipped``: rows that could not be read, as ``(line number, why)``; ``missing``: columns
    of :data:`TICK_COLUMNS` the header lacks (their readings are unknown); ``problem``: why the
    file is not used at all (no columns then).
    """

    path: Path
    columns: dict[str, np.ndarray]
    skipped: list[tuple[int, str]]
    missing: list[str]
    problem: str | None = None

    def __len__(self) -> int:
        return len(self.columns.get("tick", ()))

    def note(self) -> str | None:
        """One warning line about the skipped rows and missing columns, or None."""
        from ..inputs import Lines

        parts = [self.problem] if self.problem else []
        skipped = Lines([], self.skipped).note(self.path)
        if skipped:
            parts.append(skipped.split(": warning: ", 1)[1])
        if self.missing and not self.problem:
            parts.append(f"no column(s) {', '.join(self.missing)}: those readings are not drawn")
        return f"{self.path}: warning: {'; '.join(parts)}" if parts else None


def read_tick_table(run_dir: Path) -> TickTable | None:
    """``run_dir/ticks.csv`` (None when the record has none), bounded by ``inputs.file_mib`` and
    ``inputs.rows`` before parsing; a row cut short, of garbage or with a tick number outside
    0..``inputs.rows`` is skipped and counted."""
    from ..inputs import check_count, read_bytes

    path = Path(run_dir) / "ticks.csv"
    if not path.exists():
        return None
    data = read_bytes(path, what="tick table")
    check_count(max(0, data.count(b"\n") - 1), "rows", "rows of the tick table", str(path))
    end = data.find(b"\n")
    end = len(data) if end < 0 else end
    header = [h.strip() for h in data[:end].decode("utf-8", "replace").split(",")]
    if "tick" not in header or "t" not in header:
        return TickTable(path, {}, [], list(TICK_COLUMNS), "its first line names no 'tick' and 't' "
                         f"columns (expected {','.join(TICK_COLUMNS)}); the file is not used")
    blocks: list[np.ndarray] = []
    skipped: list[tuple[int, str]] = []
    stop = len(data) - data.endswith(b"\n")
    pos, line_no = end + 1, 2
    while pos < stop:
        cut = data.find(b"\n", pos + CHUNK_BYTES, stop)
        cut = stop if cut < 0 else cut
        block = data[pos:cut]
        blocks.append(_parse_rows(block, header, line_no, skipped))
        line_no += block.count(b"\n") + 1
        pos = cut + 1
    table = np.concatenate(blocks) if blocks else np.empty((0, len(header)))
    columns = {name: table[:, header.index(name)] for name in TICK_COLUMNS if name in header}
    missing = [name for name in TICK_COLUMNS if name not in header]
    return TickTable(path, columns, sorted(skipped), missing)


def _parse_rows(block: bytes, header: list[str], first_line: int,
                skipped: list[tuple[int, str]]) -> np.ndarray:
    """The rows of ``block`` (lines of numbers) parsed by numpy in one go, a block with a bad
    cell row by row; rows whose tick is not a count up to ``inputs.rows`` are dropped.
    Non-finite cells become NaN."""
    from ..inputs import CAPS

    width = len(header)
    good, numbers = [], []
    for i, line in enumerate(block.split(b"\n")):
        if line.count(b",") == width - 1:
            good.append(line)
            numbers.append(first_line + i)
        elif line.strip():
            skipped.append((first_line + i, f"{line.count(b',') + 1} fields, expected {width}"))
    # empty cells (a NaN reading) become 'nan'; commas at both ends make every cell comma-framed
    flat = (b"," + b",".join(good) + b",").replace(b",,", b",nan,").replace(b",,", b",nan,")
    try:
        rows = np.array(flat[1:-1].split(b","), dtype=float).reshape(-1, width) if good else None
    except ValueError:
        rows = None
    if rows is None:
        rows, numbers = _parse_each(good, numbers, width, skipped)
    rows[~np.isfinite(rows)] = np.nan
    tick = rows[:, header.index("tick")]
    bad = ~((tick >= 0) & (tick <= CAPS.rows) & (tick == np.round(tick)))
    skipped += [(numbers[i], "a tick number that is not a count") for i in np.flatnonzero(bad)]
    return rows[~bad]


def _parse_each(lines: list[bytes], numbers: list[int], width: int,
                skipped: list[tuple[int, str]]) -> tuple[np.ndarray, list[int]]:
    """Row by row (a block with a bad cell): the rows that read, and their line numbers."""
    kept, kept_numbers = [], []
    for number, line in zip(numbers, lines, strict=True):
        try:
            kept.append([float(cell) if cell.strip() else math.nan for cell in line.split(b",")])
            kept_numbers.append(number)
        except ValueError:
            skipped.append((number, "a cell that is not a number"))
    return np.array(kept, dtype=float).reshape(-1, width), kept_numbers


def read_ticks(run_dir: Path) -> list[dict[str, float]]:
    """The rows of ``ticks.csv`` as dicts (empty when the record has none)."""
    table = read_tick_table(run_dir)
    return [] if table is None else _rows(table)


def _rows(table: TickTable) -> list[dict[str, float]]:
    if not len(table):
        return []
    names, values = list(table.columns), np.column_stack(list(table.columns.values()))
    return [dict(zip(names, row, strict=True)) for row in values.tolist()]


@dataclass
class RecordedFrame:
    tick: int
    t: float
    area_px: int | None
    image: Path
    mask: Path | None


def read_frames(run_dir: Path) -> list[RecordedFrame]:
    """The saved tactile frames that can be shown (see :func:`read_frame_index`)."""
    return read_frame_index(run_dir).items


def frames_and_note(run_dir: Path) -> tuple[list[RecordedFrame], str | None]:
    """The frames that can be shown, and one warning line about the rest (or None): the frames
    are the record's extras, so an index that cannot be read at all is a warning too."""
    from ..engine.records import diagnostic_warning
    from ..errors import InputError

    path = Path(run_dir) / "tactile" / "index.csv"
    try:
        index = read_frame_index(run_dir)
    except InputError as exc:
        return [], diagnostic_warning(exc.diagnostics[0], "no tactile frames are shown")
    return index.items, index.note(path)


def read_frame_index(run_dir: Path) -> Any:
    """The saved tactile frames of ``tactile/index.csv`` as :class:`bt_gripper.inputs.Lines` of
    :class:`RecordedFrame` (no index: none). A row naming a file that is missing, outside
    ``tactile/`` or no image within ``inputs.image_mib`` / ``inputs.image_pixels`` (checked
    from its header) is skipped and counted."""
    import csv as csv_module
    import io

    from ..errors import InputError
    from ..inputs import CAPS, Lines, csv_text, image_size

    folder = Path(run_dir) / "tactile"
    path = folder / "index.csv"
    if not path.exists():
        return Lines([], [])
    out: list[RecordedFrame] = []
    skipped: list[tuple[int, str]] = []
    for number, row in enumerate(csv_module.DictReader(io.StringIO(csv_text(path, what="frame index"))), 2):
        try:
            tick, t = int(row["tick"]), float(row["t"])
            area = int(row["area_px"]) if row.get("area_px") else None
            if not (0 <= tick <= CAPS.rows and math.isfinite(t)):
                raise ValueError("tick or t out of range")
            image, mask = _frame_file(folder, row.get("image")), _frame_file(folder, row.get("mask"))
            if image is None:
                raise ValueError("no image named")
            for file in (image, mask):
                if file is not None:
                    width, height = image_size(file, what="tactile frame")
                    if width * height > CAPS.image_pixels:
                        raise ValueError(f"{file.name} is {width}x{height} px (inputs.image_pixels)")
        except InputError as exc:
            skipped.append((number, exc.diagnostics[0].message))
            continue
        except (KeyError, TypeError, ValueError) as exc:
            skipped.append((number, str(exc) or type(exc).__name__))
            continue
        out.append(RecordedFrame(tick, t, area, image, mask))
    return Lines(out, skipped)


def _frame_file(folder: Path, name: str | None) -> Path | None:
    """``folder/name`` for a plain file name of the index (none: None)."""
    if not name:
        return None
    if "/" in name or "\\" in name or name in (".", ".."):
        raise ValueError(f"'{name}' is not a file name inside tactile/")
    path = folder / name
    if not path.is_file():
        raise ValueError(f"{name} is missing")
    return path


def record_snapshots(run_dir: Path, rate_hz: float, events: list[dict[str, Any]] | None = None,
                     table: TickTable | None = None) -> list[TickSnapshot]:
    """One snapshot per recorded tick (events grouped by tick, readings from ``ticks.csv``)."""
    if events is None:
        events = read_events(run_dir)
    if table is None:
        table = read_tick_table(run_dir)
    by_tick: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        by_tick.setdefault(int(e["tick"]), []).append(e)
    rows = {int(row["tick"]): row for row in (_rows(table) if table is not None else [])}
    last = max([*by_tick, *rows], default=-1)
    dt = 1.0 / rate_hz
    out = []
    nan = math.nan
    for tick in range(last + 1):
        row = rows.get(tick)
        evs = by_tick.get(tick, [])
        if row is not None:
            t, compute = row["t"], row.get("compute_ms", nan) / 1e3
            robot = Robot(*(row.get(k, nan) for k in ROBOT_COLUMNS))
            overruns = int(row.get("overruns", nan)) if math.isfinite(row.get("overruns", nan)) else 0
        else:
            t = float(evs[0]["t"]) if evs else tick * dt
            compute, robot, overruns = None, Robot(), 0
        if not math.isfinite(t):
            t = tick * dt
        out.append(TickSnapshot(tick, t, compute, overruns, None, None, None, evs, robot))  # type: ignore[arg-type]
    return out
