"""Tree files: finding them, reading them once each, their top-level shape, subtree targets.

Subtree files must lie inside the trees search path or beside the top-level tree file, so that
a tree cannot pull in an arbitrary file of the machine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import Diagnostic, InputError
from ...fields import did_you_mean
from ..yamlsrc import Mark, YMap, display_path, parse_file

TOP_KEYS = ("name", "description", "rate_hz", "params", "blackboard", "subtrees", "root")
SUBTREE_KEYS = ("description", "params", "root")


@dataclass
class TreeFile:
    """One parsed tree file (or text): its document and local subtrees."""

    path: Path | None  # None for text loaded from memory
    display: str
    doc: YMap
    subtrees: dict[str, YMap]

    @property
    def ident(self) -> str:
        return str(self.path) if self.path is not None else self.display


def find_tree(name: str, search_path: list[Path]) -> Path:
    """A tree given as a path, or as a name (with or without ``.yaml``) in the search path."""
    candidates = [Path(name)]
    for folder in search_path:
        candidates += [folder / name, folder / f"{name}.yaml", folder / f"{name}.yml"]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    folder = next((c for c in candidates if c.is_dir()), None)
    if folder is not None:
        raise InputError(
            [
                Diagnostic(
                    name, 1, 1, f"'{display_path(folder)}' is a folder, not a tree file (give a .yaml file)"
                )
            ]
        )
    known = sorted(p.stem for folder in search_path if folder.is_dir() for p in folder.glob("*.y*ml"))
    raise InputError(
        [
            Diagnostic(
                name,
                1,
                1,
                f"tree file not found (looked in: {', '.join(display_path(f) for f in search_path)})"
                f"{did_you_mean(Path(name).stem, known)}",
            )
        ]
    )


class FileReader:
    """Reads each tree file once and checks its top-level keys; errors go to ``err``."""

    def __init__(self, err: Callable[[Mark, str], None], errors: list[Diagnostic]) -> None:
        self.err = err
        self.errors = errors
        self.files: dict[Path, TreeFile | None] = {}

    def read(self, path: Path) -> TreeFile | None:
        if path in self.files:
            return self.files[path]
        doc, errors = parse_file(str(path), display_path(path))
        self.errors += errors
        file = self.make(path, display_path(path), doc) if doc is not None else None
        self.files[path] = file
        return file

    def make(self, path: Path | None, display: str, doc: Any) -> TreeFile | None:
        if not isinstance(doc, YMap):
            self.errors.append(
                Diagnostic(
                    display,
                    1,
                    1,
                    f"a tree file must be a mapping with 'name' and 'root', got {type(doc).__name__}",
                )
            )
            return None
        for key in doc:
            if key not in TOP_KEYS:
                self.err(doc.key_mark(key), f"unknown top-level key '{key}'{did_you_mean(key, TOP_KEYS)}")
        subtrees: dict[str, YMap] = {}
        raw = doc.get("subtrees")
        if raw is not None:
            if not isinstance(raw, YMap):
                self.err(doc.value_mark("subtrees"), "subtrees: expected a mapping of name to subtree")
            else:
                for sname, sub in raw.items():
                    if not isinstance(sub, YMap):
                        self.err(raw.value_mark(sname), f"subtree '{sname}': expected a mapping with 'root'")
                        continue
                    for key in sub:
                        if key not in SUBTREE_KEYS:
                            self.err(
                                sub.key_mark(key),
                                f"subtree '{sname}': unknown key '{key}'{did_you_mean(key, SUBTREE_KEYS)}",
                            )
                    if "root" not in sub:
                        self.err(raw.key_mark(sname), f"subtree '{sname}': missing 'root'")
                    subtrees[sname] = sub
        return TreeFile(path, display, doc, subtrees)

    def subtree_target(
        self, use: str, mark: Mark, file: TreeFile, base_dir: Path, search_path: list[Path], roots: list[Path]
    ) -> tuple[YMap, TreeFile, str] | None:
        """(subtree mapping, its file, identity) of ``use``: a local subtree or a file."""
        if use in file.subtrees:
            return file.subtrees[use], file, f"{file.ident}#{use}"
        base = file.path.parent if file.path is not None else base_dir
        pathlike = use.endswith((".yaml", ".yml")) or "/" in use
        candidates: list[Path] = []
        if pathlike:
            candidates.append(base / use)
            candidates += [folder / use for folder in search_path]
        else:
            candidates += [folder / f"{use}{ext}" for folder in search_path for ext in (".yaml", ".yml")]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            local = ", ".join(file.subtrees) or "none"
            self.err(
                mark,
                f"subtree '{use}' not found (local subtrees: {local}; looked for files in "
                f"{', '.join(sorted({display_path(c.parent) for c in candidates}))})"
                f"{did_you_mean(use, list(file.subtrees))}",
            )
            return None
        real = found.resolve()
        if not any(real.is_relative_to(root) for root in roots):
            self.err(
                mark,
                f"subtree file '{use}' is outside the trees search path "
                f"({', '.join(display_path(r) for r in roots)})",
            )
            return None
        target = self.read(real)
        if target is None:
            return None
        return target.doc, target, str(real)
