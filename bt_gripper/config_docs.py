"""What the configuration's models show people: its JSON Schema and docs/configuration.md's tables.

Both are made from the typed sections (:mod:`.settings`) and the default configuration, so
neither can drift from what is checked:

- :func:`config_schema`: a JSON Schema of a config file (a layer over configs/default.yaml:
  no key is required, every unknown key is refused), each key with its description, range and
  default (the model's, or the value the default configuration writes);
- :func:`regenerate`: docs/configuration.md with every table between
  ``<!-- config: SECTION -->`` and ``<!-- end config -->`` made again, the prose around kept::

      python -m bt_gripper.config_docs docs/configuration.md        # rewrites the tables
      python main.py schema --what config --out docs/config.schema.json  # writes the schema
"""

from __future__ import annotations

import re
import sys
import types
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from .engine.config import Config, load_config
from .sections import Later, expected_words, shown
from .settings import settings_model

BLOCK = re.compile(r"(<!-- config: (?P<keys>[^>]+?) -->\n).*?(<!-- end config -->)", re.S)


# -- the JSON Schema -----------------------------------------------------------------------------
def config_schema(cfg: Config | None = None) -> dict[str, Any]:
    """The JSON Schema of a config file, with the defaults of ``cfg`` (the default configuration)."""
    cfg = cfg or load_config()
    model = settings_model()
    schema = _inlined(model)
    for name, field in model.model_fields.items():
        later = _later(field)
        if later is not None:  # a section checked only when given: its own keys
            schema["properties"][name] = {**_inlined(later), "description": field.description}
    _strip(schema)
    _add_defaults(schema, cfg.data)
    schema["properties"]["include"] = {
        "description": "files merged before this one (paths relative to it)",
        "anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "bt-gripper configuration",
            "description": ("A config file: layered over configs/default.yaml, so every key is optional "
                            "and changes only itself; an unknown key is an error (docs/configuration.md)."),
            **{k: v for k, v in schema.items() if k not in ("title", "description")}}


def _inlined(model: type[BaseModel]) -> dict[str, Any]:
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})
    return _inline(schema, defs)


def _later(field: FieldInfo) -> type[BaseModel] | None:
    """The model of a section imported only when a config has it (:class:`~..sections.Later`)."""
    later = next((m for m in field.metadata if isinstance(m, Later)), None)
    return later.model() if later is not None else None


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    """``node`` with every ``$ref`` to ``defs`` replaced by a copy of what it names (the models
    nest but never recurse), so that each place can carry its own default."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            target = _inline(defs[ref.removeprefix("#/$defs/")], defs)
            return {**target, **{k: _inline(v, defs) for k, v in node.items() if k != "$ref"}}
        return {k: _inline(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def _strip(node: Any) -> None:
    """No key is required in a layer; pydantic's titles (the field names again) go."""
    if isinstance(node, dict):
        for word in ("required", "title"):
            if not isinstance(node.get(word), dict):  # a property named so stays
                node.pop(word, None)
        for value in node.values():
            _strip(value)
    elif isinstance(node, list):
        for value in node:
            _strip(value)


def _add_defaults(node: dict[str, Any], data: Any) -> None:
    """Each property the default configuration writes gets that value as its default."""
    if not isinstance(data, dict):
        return
    properties = node.get("properties") or {}
    for key, value in data.items():
        prop = properties.get(key)
        if prop is None:
            continue
        if isinstance(value, dict) and "properties" in prop:
            _add_defaults(prop, value)
        else:
            prop["default"] = value


# -- the tables of docs/configuration.md --------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One key a config may set, as the docs show it."""

    key: str
    allowed: str
    default: str
    description: str


def keys(model: type[BaseModel] | None = None, cfg: Config | None = None) -> list[Key]:
    """Every key of the configuration (``objects.NAME.mass_g``, ``poses.NAME``), in model order."""
    cfg = cfg or load_config()
    return list(_walk(model or settings_model(), "", cfg))


def _walk(model: type[BaseModel], prefix: str, cfg: Config) -> Iterator[Key]:
    for name, field in model.model_fields.items():
        key = f"{prefix}.{name}" if prefix else name
        tp = _later(field) or _bare(field.annotation)
        inner = _bare(get_args(tp)[1]) if get_origin(tp) is dict else None
        if _is_model(tp):
            yield from _walk(tp, key, cfg)
        elif _is_model(inner):
            yield from _walk(inner, f"{key}.NAME", cfg)
        else:
            yield Key(key, _allowed(field), _default(field, key, cfg), field.description or "")


def _bare(tp: Any) -> Any:
    """``tp`` without ``| None``."""
    if get_origin(tp) in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else tp
    return tp


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _allowed(field: FieldInfo) -> str:
    words = expected_words(field.annotation, field.metadata)
    return words + (" or null" if type(None) in get_args(field.annotation) else "")


def _default(field: FieldInfo, key: str, cfg: Config) -> str:
    if ".NAME" in key:
        return "required" if field.is_required() else _code(field.get_default(call_default_factory=True))
    shipped = cfg.get(key, _MISSING)
    if shipped is not _MISSING and field.is_required():
        return f"{_code(shipped)} ({Path(cfg.locate(key).file).name})"
    if field.is_required():
        return "required"
    return _code(field.get_default(call_default_factory=True))


_MISSING = object()


def _code(value: Any) -> str:
    if isinstance(value, BaseModel):
        value = value.model_dump()
    if isinstance(value, tuple):
        value = list(value)
    if value is None or isinstance(value, bool):
        text = str(value).lower() if value is not None else "null"
    else:
        text = value if isinstance(value, str) else shown(value)
    return f"`{text}`"


def table(prefixes: list[str], cfg: Config | None = None) -> str:
    """The markdown table of every key under ``prefixes`` (``mpc``, ``sim.card``, ``-sim.card``
    leaves that part out)."""
    include = [p for p in prefixes if not p.startswith("-")]
    exclude = [p[1:] for p in prefixes if p.startswith("-")]
    rows = ["| key | allowed | default | meaning |", "|---|---|---|---|"]
    for k in keys(cfg=cfg):
        if any(_under(k.key, p) for p in include) and not any(_under(k.key, p) for p in exclude):
            cells = [f"`{k.key}`", k.allowed, k.default, k.description]
            rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def _under(key: str, prefix: str) -> bool:
    return key == prefix or key.startswith(prefix + ".")


def regenerate(text: str, cfg: Config | None = None) -> str:
    """``text`` (docs/configuration.md) with every generated table made again."""
    cfg = cfg or load_config()
    return BLOCK.sub(lambda m: m.group(1) + table(m.group("keys").split(), cfg) + m.group(3), text)


def main(argv: list[str]) -> int:
    """``python -m bt_gripper.config_docs DOC.md``: rewrite its tables."""
    doc = Path(argv[0])
    doc.write_text(regenerate(doc.read_text(encoding="utf-8")), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
