"""Skills: task behaviours registered by catalogue name with a manifest.

The engine finds them through the ``bt_gripper.skills`` entry point that ``pyproject.toml``
declares (``skill_classes``); it never imports this package by name.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any


def skill_classes() -> list[type[Any]]:
    """Every skill class defined in this package's public modules, those of its public
    sub-packages (``skills.card``) included (importing them)."""
    from bt_gripper.engine.spec import Manifest

    classes: list[type[Any]] = []
    for info in sorted(pkgutil.walk_packages(__path__, f"{__name__}."), key=lambda i: i.name):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if (
                isinstance(obj, type)
                and obj.__module__ == module.__name__
                and isinstance(obj.__dict__.get("MANIFEST"), Manifest)
            ):
                classes.append(obj)
    return classes
