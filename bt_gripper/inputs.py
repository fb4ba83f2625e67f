"""Bounded reading and safe writing of the files a person hands the project.

Every file the commands read (JSON, JSONL, CSV, XML, images, ``.npz`` archives) passes through
here, so that its size, nesting and counts are checked *before* it is parsed, decoded or
decompressed, and a file that is too big, too deep, not UTF-8 or damaged is one located line
(``FILE:LINE:COL: error: ...`` or ``FILE: error: ...``) and exit status 2, never a traceback or
gigabytes of memory. The caps are the ``inputs:`` section of the configuration
(``configs/default.yaml``); each error names its cap and how to raise it
(``--set inputs.KEY=N``). YAML trees and configs have their own bounds in
:mod:`bt_gripper.engine.yamlsrc`.

Outputs go through :func:`write_output`: a regular file is written beside its place and moved
over it (a failed write leaves the old file whole), a missing folder, a folder where the file
should go or a full disk is an :class:`InputError` naming the path.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import select
import stat
import tempfile
import time
import unicodedata
import warnings
import zipfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import Diagnostic, InputError

MIB = 1 << 20


@dataclass(frozen=True)
class Caps:
    """The bounds of ``inputs:``; every cap is raised with ``--set inputs.KEY=N``."""

    file_mib: float = 64.0
    """JSON, JSONL, CSV and other files read whole."""
    xml_mib: float = 8.0
    """BehaviorTree.CPP XML files."""
    image_mib: float = 64.0
    """An image file on disk."""
    image_pixels: int = 25_000_000
    """Width times height of an image, read from its header before decoding."""
    array_mib: float = 256.0
    """One array of an ``.npz`` archive, uncompressed (read from the archive's directory)."""
    nesting: int = 100
    """Levels of nested lists and mappings in JSON and XML."""
    rows: int = 1_000_000
    """Rows of a CSV file or lines of a JSONL file."""
    grid_cells: int = 10_000
    """Cells of a sweep grid."""
    trials: int = 100_000
    """Trials of one ``trials`` or ``sweep`` command (cells times ``--n``)."""
    presses: int = 10_000
    """Presses or frames one command reads or renders."""
    xml_elements: int = 30_000
    """Elements of an XML file (a tree at the loader's 20,000 nodes plus its node models)."""
    xml_attribute_kib: float = 64.0
    """One XML attribute's value."""


CAPS = Caps()
_FIELDS = {f.name: f for f in dataclasses.fields(Caps)}


def caps_problems(section: Any) -> list[tuple[str, str]]:
    """Problems of the config's ``inputs:`` section as ``(dotted key, message)``."""
    if section is None:
        return []
    if not isinstance(section, Mapping):
        return [("inputs", f"expected a mapping of caps, got {type(section).__name__}")]
    out: list[tuple[str, str]] = []
    for key, value in section.items():
        spec = _FIELDS.get(str(key))
        if spec is None:
            from difflib import get_close_matches

            close = get_close_matches(str(key), _FIELDS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            out.append((f"inputs.{key}", f"unknown cap{hint}; known: {', '.join(_FIELDS)}"))
            continue
        integer = spec.type in (int, "int")
        ok = isinstance(value, int if integer else (int, float)) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or value <= 0:
            kind = "an integer" if integer else "a number"
            out.append((f"inputs.{key}", f"expected {kind} > 0, got {value!r}"))
    return out


def configure(section: Any) -> Caps:
    """Sets :data:`CAPS` from the config's ``inputs:`` section (checked before: see
    :func:`caps_problems`); returns them."""
    global CAPS
    CAPS = Caps(**dict(section or {}))
    return CAPS


def cap_hint(key: str) -> str:
    """How to raise cap ``key``, for an error message."""
    return f"inputs.{key}; raise it with --set inputs.{key}=N"


def _fail(where: str | Path, message: str, line: int = 0, col: int = 0) -> InputError:
    """One located error; the place is shown escaped (a file name may hold a newline)."""
    return InputError([Diagnostic(printable(str(where), 1000), line, col, message)])


def check_count(count: int, key: str, what: str, where: str) -> None:
    """Raises :class:`InputError` at ``where`` if ``count`` is above cap ``key``."""
    cap = getattr(CAPS, key)
    if count > cap:
        raise _fail(where, f"{what}: {count} is above the cap of {cap:g} ({cap_hint(key)})")


def _mib(size_bytes: int) -> str:
    """A size for a message: MiB with one decimal, or bytes or KiB when it is small."""
    if size_bytes >= MIB // 10:
        return f"{size_bytes / MIB:.1f} MiB"
    return f"{size_bytes / 1024:.1f} KiB" if size_bytes >= 1024 else f"{size_bytes} bytes"


# -- reading ------------------------------------------------------------------------------------
def read_bytes(path: str | Path, *, what: str = "file", cap: str = "file_mib") -> bytes:
    """The bytes of ``path``, read only if it is a regular file no larger than cap ``cap``."""
    p = Path(path)
    limit = int(getattr(CAPS, cap) * MIB)
    try:
        st = p.stat()
        if p.is_dir():
            raise _fail(p, f"cannot read the {what}: it is a folder")
        if stat.S_ISSOCK(st.st_mode):
            raise _fail(p, f"cannot read the {what}: it is a socket, not a file")
        if stat.S_ISFIFO(st.st_mode):  # `<(command)`, a named pipe: bounded in size and in time
            data = _read_pipe(p, limit, what)
        else:
            if st.st_size > limit:
                raise _fail(p, f"the {what} is {_mib(st.st_size)}, above the cap of "
                               f"{getattr(CAPS, cap):g} MiB ({cap_hint(cap)})")
            with p.open("rb") as fh:
                data = fh.read(limit + 1)  # a device or a growing file: never more than the cap
    except OSError as exc:
        raise _fail(p, f"cannot read the {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise _fail(p, f"the {what} is larger than the cap of {getattr(CAPS, cap):g} MiB "
                       f"({cap_hint(cap)})")
    return data


PIPE_IDLE_S = 10.0
"""A pipe that gives no data (and is not closed) for this long is refused, never waited on."""


def _read_pipe(path: Path, limit: int, what: str) -> bytes:
    """At most ``limit + 1`` bytes of a pipe, never waiting long: opened without blocking, it
    waits at most :data:`PIPE_IDLE_S` for a writer to come and, between its writes, for data."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        chunks: list[bytes] = []
        size, deadline = 0, time.monotonic() + PIPE_IDLE_S
        while size <= limit:
            try:
                chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            except BlockingIOError:  # a writer, no data yet
                if not select.select([fd], [], [], max(0.0, deadline - time.monotonic()))[0]:
                    raise _fail(path, f"cannot read the {what}: the pipe gave nothing for "
                                      f"{PIPE_IDLE_S:g} s") from None
                continue
            if chunk:
                chunks.append(chunk)
                size += len(chunk)
                deadline = time.monotonic() + PIPE_IDLE_S
            elif chunks:
                break  # the writer closed: the end
            elif time.monotonic() < deadline:
                time.sleep(0.01)  # no writer yet (`<(command)` opens it at once; a named pipe later)
            else:
                raise _fail(path, f"cannot read the {what}: nothing wrote to the pipe for {PIPE_IDLE_S:g} s")
        return b"".join(chunks)
    finally:
        os.close(fd)


def decode_utf8(data: bytes, where: str | Path, what: str = "file") -> str:
    """``data`` as UTF-8 text; a bad byte is an error at its line and column."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise _fail(where, f"the {what} is not UTF-8 text (byte 0x{data[exc.start]:02x})",
                    line, col) from None


def read_text(path: str | Path, *, what: str = "file", cap: str = "file_mib") -> str:
    """The UTF-8 text of ``path`` within cap ``cap`` (see :func:`read_bytes`)."""
    return decode_utf8(read_bytes(path, what=what, cap=cap), path, what)


_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)  # unrolled: no backtracking
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def json_depth(text: str | bytes) -> int:
    """How deeply lists and objects nest in JSON ``text``, found without parsing it."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    depth = deepest = 0
    for b in brackets:
        if b in b"[{":
            depth += 1
            deepest = max(deepest, depth)
        else:
            depth -= 1
    return deepest


def parse_json(text: str | bytes, where: str | Path, what: str = "file") -> Any:
    """JSON ``text``, after checking its nesting against ``inputs.nesting``; a syntax error
    is located at its line and column."""
    if json_depth(text) > CAPS.nesting:
        raise _fail(where, f"the {what} nests deeper than {CAPS.nesting} levels "
                           f"({cap_hint('nesting')})")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(where, f"the {what} is not valid JSON: {exc.msg}", exc.lineno, exc.colno) from None
    except (UnicodeDecodeError, RecursionError, ValueError) as exc:
        raise _fail(where, f"the {what} is not valid JSON: {exc}") from None


def load_json(path: str | Path, *, what: str = "file") -> Any:
    """The JSON value in ``path``, bounded in size and nesting."""
    return parse_json(read_text(path, what=what), path, what)


@dataclass
class Lines:
    """What :func:`read_jsonl` kept and what it skipped (``(line number, why)``)."""

    items: list[Any]
    skipped: list[tuple[int, str]]

    def note(self, path: str | Path) -> str | None:
        """One line for a person about the skipped lines, or None."""
        if not self.skipped:
            return None
        first = ", ".join(f"{n} ({why})" for n, why in self.skipped[:3])
        more = f" and {len(self.skipped) - 3} more" if len(self.skipped) > 3 else ""
        return f"{path}: warning: skipped {len(self.skipped)} unreadable line(s): line {first}{more}"


def read_jsonl(path: str | Path, *, what: str = "file",
               check: Callable[[dict[str, Any]], str | None] | None = None) -> Lines:
    """Every JSON object of a JSONL file, one per line; a line cut short by a crash, a garbage
    line, a line that is not an object, or one that ``check`` says why to skip, is skipped and
    counted with its line number, never fatal."""
    data = read_bytes(path, what=what)
    lines = data.split(b"\n")
    check_count(len(lines) - (1 if lines and not lines[-1] else 0), "rows", f"lines of the {what}", str(path))
    items: list[Any] = []
    skipped: list[tuple[int, str]] = []
    for number, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        try:
            line = raw.decode("utf-8")
        except UnicodeDecodeError:
            skipped.append((number, "not UTF-8"))
            continue
        if json_depth(raw) > CAPS.nesting:
            skipped.append((number, f"nests deeper than {CAPS.nesting} levels"))
            continue
        try:
            value = json.loads(line)
        except (json.JSONDecodeError, RecursionError, ValueError) as exc:
            skipped.append((number, getattr(exc, "msg", None) or str(exc)))
            continue
        if not isinstance(value, dict):
            skipped.append((number, f"a {type(value).__name__}, not an object"))
            continue
        why = check(value) if check is not None else None
        if why:
            skipped.append((number, why))
            continue
        items.append(value)
    return Lines(items, skipped)


def csv_text(path: str | Path, *, what: str = "file") -> str:
    """The text of a CSV file within ``inputs.file_mib`` and ``inputs.rows``."""
    text = read_text(path, what=what)
    check_count(text.count("\n"), "rows", f"rows of the {what}", str(path))
    return text


def image_size(path: str | Path, *, what: str = "image") -> tuple[int, int]:
    """``(width, height)`` of an image file from its header (Pillow reads no pixels)."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    read_bytes_limit = int(CAPS.image_mib * MIB)
    try:
        if p.is_dir():
            raise _fail(p, f"cannot read the {what}: it is a folder")
        size = p.stat().st_size
        if size > read_bytes_limit:
            raise _fail(p, f"the {what} is {_mib(size)}, above the cap of {CAPS.image_mib:g} MiB "
                           f"({cap_hint('image_mib')})")
        with warnings.catch_warnings():  # Pillow's bomb check is ours, made after reading the size
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
            try:
                with Image.open(p) as im:  # reads the header only
                    width, height = im.size
            finally:
                Image.MAX_IMAGE_PIXELS = saved
    except OSError as exc:
        if isinstance(exc, UnidentifiedImageError):
            raise _fail(p, f"the {what} is not an image file that can be read") from None
        raise _fail(p, f"cannot read the {what}: {exc.strerror or exc}") from None
    except (Image.DecompressionBombError, ValueError, SyntaxError) as exc:
        raise _fail(p, f"cannot read the {what}'s header: {exc}") from None
    return int(width), int(height)


def read_image(path: str | Path, flags: int | None = None, *, what: str = "image",
               min_side_px: int = 1) -> Any:
    """An image decoded with OpenCV after its header's dimensions pass ``inputs.image_pixels``
    (and each side is at least ``min_side_px``); BGR by default."""
    import cv2

    width, height = image_size(path, what=what)
    if width * height > CAPS.image_pixels:
        raise _fail(path, f"the {what} is {width}x{height} px, above the cap of {CAPS.image_pixels} px "
                          f"({cap_hint('image_pixels')})")
    if min(width, height) < min_side_px:
        raise _fail(path, f"the {what} is {width}x{height} px; it needs at least {min_side_px} px "
                          "on each side")
    _check_decodes(Path(path), what)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if flags is None else flags)
    if image is None:
        raise _fail(path, f"cannot decode the {what}")
    return image


def _check_decodes(path: Path, what: str) -> None:
    """Decodes the image once with Pillow, which raises on a file cut short or damaged where
    libpng and libjpeg (behind OpenCV) print to standard error and return part of the image."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                im.load()
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise _fail(path, f"the {what} is cut short or damaged ({printable(str(exc), 120)})") from None


def npz_arrays(path: str | Path, names: tuple[str, ...] | None = None, *,
               what: str = "archive") -> dict[str, Any]:
    """The arrays of an ``.npz`` archive (no pickles), each member's uncompressed size checked
    against ``inputs.array_mib`` from the archive's directory before anything is inflated."""
    import numpy as np

    p = Path(path)
    data = read_bytes(p, what=what, cap="array_mib")
    limit = int(CAPS.array_mib * MIB)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            members = {info.filename: info for info in zf.infolist()}
            for info in members.values():
                if info.file_size > limit:
                    raise _fail(p, f"the {what}'s array {info.filename.removesuffix('.npy')!r} is "
                                   f"{info.file_size / MIB:.0f} MiB uncompressed, above the cap of "
                                   f"{CAPS.array_mib:g} MiB ({cap_hint('array_mib')})")
            out: dict[str, Any] = {}
            for filename, _info in members.items():
                name = filename.removesuffix(".npy")
                if names is not None and name not in names:
                    continue
                with zf.open(filename) as fh:
                    out[name] = np.lib.format.read_array(fh, allow_pickle=False)
    except InputError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise _fail(p, f"the {what} is damaged or not an .npz archive: {exc}") from None
    return out


def real_files(folder: Path, pattern: str = "*") -> Iterator[Path]:
    """The files under ``folder`` matching ``pattern``, refusing a symlink that loops or leaves
    for a folder already walked (it would count the same frames twice, under two labels)."""
    seen: set[Path] = set()
    root = folder.resolve()
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=True):
        here = Path(dirpath)
        real = here.resolve()
        if real in seen or (real != root and here.is_symlink() and root in real.parents):
            raise _fail(here, "a symbolic link leads back into a folder already read (a loop or a "
                              "second path to the same frames)")
        seen.add(real)
        dirnames.sort()
        for name in sorted(filenames):
            path = here / name
            if path.match(pattern):
                yield path


# -- text for a person --------------------------------------------------------------------------
def printable(text: str, max_chars: int = 200) -> str:
    """``text`` with control and other invisible characters shown as escapes, shortened."""
    out = "".join(
        ch if (ch == " " or unicodedata.category(ch)[0] not in "CZ") else ch.encode("unicode_escape").decode()
        for ch in str(text)
    )
    return out if len(out) <= max_chars else out[: max_chars - 1] + "…"


# -- writing ------------------------------------------------------------------------------------
def writable_path(path: str | Path, what: str) -> Path:
    """``path`` if a file can be written there (its folder exists, it is no folder); else an
    :class:`InputError` naming the path, before any work is done."""
    p = Path(path)
    if p.is_dir():
        raise _fail(p, f"cannot write the {what}: it is a folder")
    parent = p.parent
    if not parent.exists():
        raise _fail(p, f"cannot write the {what}: the folder '{parent}' does not exist")
    if not parent.is_dir():
        raise _fail(p, f"cannot write the {what}: '{parent}' is not a folder")
    return p


def write_output(path: str | Path, data: str | bytes, what: str) -> Path:
    """Writes ``data`` to ``path``; a regular file is replaced whole or not at all."""
    p = writable_path(path, what)
    blob = data.encode("utf-8") if isinstance(data, str) else data
    try:
        if p.exists() and not p.is_file():  # a device or a pipe (/dev/stdout, /dev/full): write into it
            with p.open("wb") as fh:
                fh.write(blob)
            return p
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(blob)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise _fail(p, f"cannot write the {what}: {exc.strerror or exc}") from None
    return p


def make_folder(path: str | Path, what: str) -> Path:
    """Creates folder ``path`` (and its parents); a file in the way or no permission is an
    :class:`InputError` naming the path."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise _fail(p, f"cannot create the {what}: a file is in the way") from None
    except OSError as exc:
        raise _fail(p, f"cannot create the {what}: {exc.strerror or exc}") from None
    if not p.is_dir():
        raise _fail(p, f"cannot create the {what}: it is not a folder")
    return p


def number_option(*, gt: float | None = None, ge: float | None = None, le: float | None = None,
                  integer: bool = False) -> Any:
    """An ``argparse`` ``type=``: a finite number (an int if ``integer``) within the bounds;
    NaN and infinity are refused like any other bad value. (Counts are checked against their
    caps with :func:`check_count` once the configuration is loaded.)"""
    import argparse

    def parse(text: str) -> float | int:
        try:
            value: float | int = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if integer else 'a number'}, got '{text}'") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got '{text}'")
        for bound, bad, word in ((gt, lambda b: value <= b, ">"), (ge, lambda b: value < b, ">="),
                                 (le, lambda b: value > b, "<=")):
            if bound is not None and bad(bound):
                raise argparse.ArgumentTypeError(f"expected a number {word} {bound:g}, got '{text}'")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse
