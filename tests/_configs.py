"""The default configuration as tests start from it: merged with its includes, as a run reads it."""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bt_gripper.engine.config import load_config

ROOT = Path(__file__).resolve().parent.parent
_DEFAULT: list[dict[str, Any]] = []


def default_config() -> dict[str, Any]:
    """A copy of the merged default configuration (configs/default.yaml and its includes) that
    a test may change."""
    if not _DEFAULT:
        _DEFAULT.append(load_config().data)
    return copy.deepcopy(_DEFAULT[0])


def checked(config: Mapping[str, Any]) -> Any:
    """A whole plain config mapping checked as a run checks it (``bt_gripper.settings``), the
    settings a backend is built from; ConfigFieldError at the first bad key."""
    from bt_gripper.settings import settings_model

    return settings_model().parse(config)


def empty_cell_config() -> dict[str, Any]:
    """:func:`default_config` with an empty bin and no card: the simulated cell as
    configs/default.yaml alone describes it, without what objects.yaml and card.yaml add."""
    config = default_config()
    config["sim"]["object"] = None
    config["sim"]["card"]["present"] = False
    return config


def loopback_hardware(folder: Path) -> Path:
    """configs/hardware.yaml with every address and device path pointed at loopback, written to
    ``folder`` (nothing connects; the real cell's addresses are never used in tests)."""
    text = (ROOT / "configs" / "hardware.yaml").read_text(encoding="utf-8")
    text = re.sub(r"host: 192\.168\.\d+\.\d+", "host: 127.0.0.1", text)
    text = text.replace("port: /dev/ttyACM0", "port: /dev/null")
    assert "192.168." not in re.sub(r"#.*", "", text)
    path = folder / "hardware_loopback.yaml"
    path.write_text(text, encoding="utf-8")
    return path
