"""Safe YAML loading that keeps line and column of every key and value.

Tree and config files are composed with PyYAML's safe composer (libyaml when present) and
converted to :class:`YMap` / :class:`YList` (plain dict and list subclasses that carry positions),
so that every error can be reported as ``FILE:LINE:COL``. YAML tags other than the standard scalar
and collection tags are refused: a tag is an error here, not a feature.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import yaml

from ..errors import Diagnostic

MAX_FILE_BYTES = 1 << 20
MAX_YAML_DEPTH = 256  # collections; protects the recursive composer. Tree depth is checked apart.
#: values a document may hold with every alias expanded: far above any tree or config, far below
#: what an alias bomb ("billion laughs") expands to, and walked by the loader in well under a second
MAX_EXPANDED_VALUES = 200_000

_Loader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_TAG = "tag:yaml.org,2002:"
_SCALAR_TAGS = {f"{_TAG}{t}" for t in ("str", "int", "float", "bool", "null")}
_TIMESTAMP = f"{_TAG}timestamp"
_MAP, _SEQ = f"{_TAG}map", f"{_TAG}seq"


@dataclass(frozen=True)
class Mark:
    """A 1-based position in a source file."""

    file: str
    line: int
    col: int

    def error(self, message: str) -> Diagnostic:
        return Diagnostic(self.file, self.line, self.col, message)


class YMap(dict):  # type: ignore[type-arg]
    """A mapping from a YAML file, with the position of itself, its keys and its values."""

    mark: Mark
    key_marks: dict[str, Mark]
    value_marks: dict[str, Mark]

    def key_mark(self, key: str) -> Mark:
        return self.key_marks.get(key, self.mark)

    def value_mark(self, key: str) -> Mark:
        return self.value_marks.get(key, self.mark)


class YList(list):  # type: ignore[type-arg]
    """A sequence from a YAML file, with the position of itself and of each item."""

    mark: Mark
    item_marks: list[Mark]

    def item_mark(self, index: int) -> Mark:
        return self.item_marks[index] if index < len(self.item_marks) else self.mark


class _Invalid:
    """A value that already produced an error (a tag, a bad reference): later checks skip it."""

    def __repr__(self) -> str:
        return "<invalid>"


INVALID_VALUE: Any = _Invalid()


def display_path(path: str | os.PathLike[str]) -> str:
    """A path as a person reads it: relative to the working folder when inside it."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return str(path)
    return str(path) if rel.startswith("..") else rel


def mark_of(node: yaml.Node, file: str) -> Mark:
    return Mark(file, node.start_mark.line + 1, node.start_mark.column + 1)


def make_map(items: dict[str, Any], mark: Mark) -> YMap:
    """A YMap built in code (``--set`` values, defaults), every position at ``mark``."""
    out = YMap(items)
    out.mark, out.key_marks, out.value_marks = mark, {}, {}
    return out


def _tag_message(tag: str) -> str:
    shown = "!!" + tag.removeprefix(_TAG) if tag.startswith(_TAG) else tag
    return f"YAML tags are not allowed: '{shown}'"


class _TooLargeError(Exception):
    def __init__(self, mark: Mark) -> None:
        self.mark = mark


class _Converter:
    """Composed nodes to YMap/YList/scalars, with the size of every value counted expanded.

    Aliases share composed nodes: each is converted once (so conversion stays linear), but its
    size counts at every use, because everything after parsing (``$params`` resolution, config
    merging, records) walks the value as if expanded. A document whose expanded size passes
    :data:`MAX_EXPANDED_VALUES` is refused, so no later walk can be made to take for ever.
    """

    def __init__(self, file: str) -> None:
        self.file = file
        self.errors: list[Diagnostic] = []
        self._constructor = yaml.constructor.SafeConstructor()
        self._memo: dict[int, Any] = {}
        self._sizes: dict[int, int] = {}
        self._open: set[int] = set()
        self.total = 0

    def convert_root(self, node: yaml.Node) -> Any:
        try:
            value = self.convert(node)
        except _TooLargeError as exc:
            self.errors.append(
                exc.mark.error(
                    f"the document expands to more than {MAX_EXPANDED_VALUES} values through "
                    "YAML aliases (an alias bomb?)"
                )
            )
            return None
        return value

    def size(self, node: yaml.Node) -> int:
        return self._sizes.get(id(node), 1)

    def convert(self, node: yaml.Node) -> Any:
        done = self._memo.get(id(node))
        if done is not None:
            self._count(self._sizes[id(node)], node)
            return done
        if id(node) in self._open:
            mark = mark_of(node, self.file)
            self.errors.append(mark.error("a YAML alias refers to a value that contains it"))
            return INVALID_VALUE
        before = self.total
        self._open.add(id(node))
        try:
            out = self._convert(node)
        finally:
            self._open.discard(id(node))
        if isinstance(out, (YMap, YList)):
            self._memo[id(node)] = out
            self._sizes[id(node)] = self.total - before
        return out

    def _count(self, n: int, node: yaml.Node) -> None:
        self.total += n
        if self.total > MAX_EXPANDED_VALUES:
            raise _TooLargeError(mark_of(node, self.file))

    def _convert(self, node: yaml.Node) -> Any:
        self._count(1, node)
        mark = mark_of(node, self.file)
        tag = node.tag or ""
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)) and tag not in (_MAP, _SEQ):
            self.errors.append(mark.error(_tag_message(tag)))
            return INVALID_VALUE
        if isinstance(node, yaml.MappingNode):
            out: Any = self._mapping(node, mark)
        elif isinstance(node, yaml.SequenceNode):
            out = YList()
            out.mark, out.item_marks = mark, []
            for item in node.value:
                out.append(self.convert(item))
                out.item_marks.append(mark_of(item, self.file))
        else:
            out = self._scalar(node, mark, tag)
        return out

    def _scalar(self, node: yaml.Node, mark: Mark, tag: str) -> Any:
        if tag == _TIMESTAMP:
            return node.value  # dates stay text: no datetime objects in trees or configs
        if tag not in _SCALAR_TAGS:
            self.errors.append(mark.error(_tag_message(tag)))
            return INVALID_VALUE
        try:
            return self._constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            self.errors.append(mark.error(f"bad {tag.removeprefix(_TAG)} value '{node.value}': {exc}"))
            return INVALID_VALUE
        except ValueError:  # Python refuses to convert integers of more than 4300 digits
            digits = sum(c.isdigit() for c in str(node.value))
            self.errors.append(mark.error(f"number too long: {digits} digits"))
            return INVALID_VALUE

    def _mapping(self, node: yaml.MappingNode, mark: Mark) -> YMap:
        out = make_map({}, mark)
        for key_node, value_node in node.value:
            key_mark = mark_of(key_node, self.file)
            if not isinstance(key_node, yaml.ScalarNode):
                self.errors.append(key_mark.error("a mapping key must be a plain name"))
                continue
            if key_node.tag == f"{_TAG}merge":
                self.errors.append(key_mark.error("YAML merge keys ('<<') are not supported"))
                continue
            if key_node.tag not in _SCALAR_TAGS | {_TIMESTAMP}:
                self.errors.append(key_mark.error(_tag_message(key_node.tag)))
            key = str(key_node.value)
            if key in out:
                self.errors.append(
                    key_mark.error(f"duplicate key '{key}' (first at line {out.key_marks[key].line})")
                )
                continue
            out[key] = self.convert(value_node)
            out.key_marks[key] = key_mark
            out.value_marks[key] = mark_of(value_node, self.file)
        return out


def _syntax_error(exc: yaml.YAMLError, file: str, text: str = "") -> Diagnostic:
    if isinstance(exc, yaml.reader.ReaderError):  # a character YAML refuses, at an offset
        at = min(max(int(exc.position), 0), len(text))
        line = text.count("\n", 0, at) + 1
        col = at - (text.rfind("\n", 0, at) + 1) + 1
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        return Diagnostic(file, line, col, f"YAML syntax error: the character {char!r} is not allowed "
                                           f"({exc.reason})")
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    text = f"YAML syntax error: {problem}" + (f" ({context})" if context else "")
    if mark is None:
        return Diagnostic(file, 1, 1, text)
    return Diagnostic(file, mark.line + 1, mark.column + 1, text)


def parse_text(text: str, file: str) -> tuple[Any, list[Diagnostic]]:
    """Parse one YAML document; returns (value or None, diagnostics)."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        return None, [Diagnostic(file, 1, 1, f"file is larger than {MAX_FILE_BYTES // 1024} KiB")]
    try:
        depth = 0
        for event in yaml.parse(text, Loader=_Loader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    m = event.start_mark
                    return None, [
                        Diagnostic(
                            file, m.line + 1, m.column + 1, f"nesting deeper than {MAX_YAML_DEPTH} levels"
                        )
                    ]
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
        root = yaml.compose(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        return None, [_syntax_error(exc, file, text)]
    if root is None:
        return None, [Diagnostic(file, 1, 1, "file is empty")]
    conv = _Converter(file)
    value = conv.convert_root(root)
    if value is None:
        return None, conv.errors
    return value, conv.errors


def parse_file(path: str, display_name: str | None = None) -> tuple[Any, list[Diagnostic]]:
    """Read and parse a YAML file; a missing or unreadable file is a diagnostic, not an exception."""
    name = display_name or path
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        return None, [Diagnostic(name, 1, 1, f"cannot read file: {exc.strerror or exc}")]
    if len(data) > MAX_FILE_BYTES:
        return None, [Diagnostic(name, 1, 1, f"file is larger than {MAX_FILE_BYTES // 1024} KiB")]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return None, [Diagnostic(name, 1, 1, f"file is not UTF-8 text ({exc.reason})")]
    return parse_text(text, name)


def plain(value: Any) -> Any:
    """Strip positions: YMap/YList to dict/list, recursively."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value
