"""RTDE protocol 2 on the wire: package framing, setup requests and replies, data recipes.

A package is ``uint16 size`` (big-endian, the 3-byte header included), ``uint8 type``, then
the payload; every number is big-endian and DOUBLE is IEEE binary64 (UR's RTDE guide,
ur_rtde ``rtde.cpp``). This module is pure encoding and decoding with bounds: it raises
:class:`ProtocolError` for anything malformed and never touches a socket.
"""

from __future__ import annotations

import enum
import functools
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

PROTOCOL_VERSION = 2
HEADER = struct.Struct(">HB")
# Bounds on what a client may send (the largest package ur_rtde sends is ~1.2 kB: the
# 58-name default output recipe).
MAX_PACKAGE_BYTES = 16 * 1024
MAX_RECIPE_FIELDS = 256
MAX_FIELD_NAME_CHARS = 64

NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"


class ProtocolError(ValueError):
    """A package that breaks the protocol; the connection that sent it is closed."""


class MessageType(enum.IntEnum):
    """RTDE package types (ur_rtde ``rtde.h``; UR's RTDE guide)."""

    REQUEST_PROTOCOL_VERSION = 86  # 'V'
    GET_URCONTROL_VERSION = 118  # 'v'
    TEXT_MESSAGE = 77  # 'M'
    DATA_PACKAGE = 85  # 'U'
    CONTROL_PACKAGE_SETUP_OUTPUTS = 79  # 'O'
    CONTROL_PACKAGE_SETUP_INPUTS = 73  # 'I'
    CONTROL_PACKAGE_START = 83  # 'S'
    CONTROL_PACKAGE_PAUSE = 80  # 'P'


# RTDE data types and their struct codes (UR's RTDE guide, "Data types").
DATA_TYPE_CODES: dict[str, str] = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}
_VECTOR_LENGTHS = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}


def encode_package(kind: int, payload: bytes = b"") -> bytes:
    """One framed package."""
    size = HEADER.size + len(payload)
    if size > 0xFFFF:
        raise ProtocolError(f"package of {size} bytes does not fit the 16-bit size field")
    return HEADER.pack(size, kind) + payload


class PackageReader:
    """Splits a byte stream into (type, payload) packages, bounded by ``max_bytes``."""

    def __init__(self, max_bytes: int = MAX_PACKAGE_BYTES) -> None:
        self._buffer = bytearray()
        self._max_bytes = max_bytes

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """Adds received bytes; returns the packages now complete."""
        self._buffer += data
        out: list[tuple[int, bytes]] = []
        while len(self._buffer) >= HEADER.size:
            size, kind = HEADER.unpack_from(self._buffer)
            if size < HEADER.size or size > self._max_bytes:
                raise ProtocolError(f"package size {size} outside [{HEADER.size}, "
                                    f"{self._max_bytes}]")
            if len(self._buffer) < size:
                break
            out.append((kind, bytes(self._buffer[HEADER.size:size])))
            del self._buffer[:size]
        return out


def decode_protocol_version(payload: bytes) -> int:
    """The protocol version a 'V' request asks for."""
    if len(payload) != 2:
        raise ProtocolError(f"'V' payload of {len(payload)} bytes, expected 2")
    return int(struct.unpack(">H", payload)[0])


def encode_accepted(kind: int, accepted: bool) -> bytes:
    """The one-byte answer to 'V', 'S' or 'P'."""
    return encode_package(kind, bytes([1 if accepted else 0]))


def encode_controller_version(version: Sequence[int]) -> bytes:
    """The 'v' reply: major, minor, bugfix, build as uint32."""
    return encode_package(MessageType.GET_URCONTROL_VERSION, struct.pack(">IIII", *version))


def _names(text: bytes) -> list[str]:
    try:
        decoded = text.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ProtocolError("recipe names are not ASCII") from exc
    # ur_rtde joins the names with a trailing comma; drop the empty name after it.
    names = [n.strip() for n in decoded.split(",")]
    while names and names[-1] == "":
        names.pop()
    if not names:
        raise ProtocolError("empty recipe")
    if len(names) > MAX_RECIPE_FIELDS:
        raise ProtocolError(f"recipe of {len(names)} fields (at most {MAX_RECIPE_FIELDS})")
    for name in names:
        if not name or len(name) > MAX_FIELD_NAME_CHARS:
            raise ProtocolError(f"bad recipe field name {name[:80]!r}")
    return names


def decode_output_setup(payload: bytes) -> tuple[float, list[str]]:
    """An 'O' request (protocol 2): the frequency in Hz and the variable names."""
    if len(payload) < 9:
        raise ProtocolError(f"'O' payload of {len(payload)} bytes is too short")
    (frequency_hz,) = struct.unpack(">d", payload[:8])
    return float(frequency_hz), _names(payload[8:])


def decode_input_setup(payload: bytes) -> list[str]:
    """An 'I' request: the variable names."""
    return _names(payload)


def encode_setup_reply(kind: int, recipe_id: int, types: Sequence[str]) -> bytes:
    """The 'O' / 'I' reply: recipe id then the comma-separated types (or NOT_FOUND, IN_USE)."""
    return encode_package(kind, bytes([recipe_id & 0xFF]) + ",".join(types).encode("ascii"))


@dataclass(frozen=True)
class Recipe:
    """A set-up output or input recipe: its id, the names and their RTDE types."""

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[str, ...]

    @functools.cached_property
    def layout(self) -> struct.Struct:
        """The struct of the payload after the recipe id byte."""
        return struct.Struct(">" + "".join(DATA_TYPE_CODES[t] for t in self.types))

    def encode(self, values: Sequence[Any]) -> bytes:
        """A 'U' package of ``values`` (one per name; vectors as sequences)."""
        flat: list[Any] = []
        for value, kind in zip(values, self.types, strict=True):
            if kind in _VECTOR_LENGTHS:
                flat.extend(value)
            else:
                flat.append(value)
        return encode_package(MessageType.DATA_PACKAGE,
                              bytes([self.recipe_id]) + self.layout.pack(*flat))

    def decode(self, payload: bytes) -> list[Any]:
        """The values of a 'U' payload (recipe id byte included); checks its exact length."""
        layout = self.layout
        if len(payload) != 1 + layout.size:
            raise ProtocolError(f"data package for recipe {self.recipe_id} has "
                                f"{len(payload) - 1} bytes, expected {layout.size}")
        flat = list(layout.unpack_from(payload, 1))
        out: list[Any] = []
        for kind in self.types:
            n = _VECTOR_LENGTHS.get(kind, 1)
            out.append(tuple(flat[:n]) if n > 1 else flat[0])
            del flat[:n]
        return out


def build_recipe(recipe_id: int, names: Sequence[str],
                 type_of: Callable[[str], str | None]) -> tuple[Recipe | None, list[str]]:
    """The recipe for ``names`` (None if any is unknown) and the types to reply with."""
    types = [type_of(name) or NOT_FOUND for name in names]
    if NOT_FOUND in types:
        return None, types
    return Recipe(recipe_id, tuple(names), tuple(types)), types
