"""Shared fixtures: every test starts from a clean py_trees blackboard."""

from __future__ import annotations

import copy
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from bt_gripper.engine.blackboard import Blackboard  # noqa: E402

#: Modules whose tests involve real time, signals, threads talking to fake peers or other
#: processes. They carry the ``realtime`` mark; CI runs them a second time while busy-loop
#: processes keep every core busy (.ci/run), so none may depend on an idle machine.
REALTIME_MODULES = {
    "test_engine_signals", "test_executor", "test_gelsight_camera", "test_hostile_input",
    "test_maestro", "test_monitor", "test_monitor_browser", "test_monitor_process",
    "test_real_backend", "test_real_tree", "test_realtime_runs", "test_safety_latch",
    "test_safety_peers", "test_safety_stale", "test_startup", "test_sweep", "test_ur5e",
    "test_emulated", "test_ur5e_preflight", "test_ur_emulator", "test_wsg_driver",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        module = item.module.__name__.rpartition(".")[2] if item.module is not None else ""
        if module in REALTIME_MODULES or module.startswith("test_hostile_"):
            item.add_marker(pytest.mark.realtime)


@pytest.fixture(autouse=True)
def clean_blackboard() -> Iterator[None]:
    Blackboard.reset()
    yield
    Blackboard.reset()


@pytest.fixture(autouse=True)
def loopback_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """No test may open a connection beyond 127.0.0.0/8 (never the cell's 192.168.x)."""
    from drivers.fakes.netguard import loopback_only as guard

    guard(monkeypatch)


@pytest.fixture(scope="session")
def base_config() -> dict[str, Any]:
    """configs/default.yaml as written (without its includes): the simulated cell's sections."""
    return yaml.safe_load((ROOT / "configs" / "default.yaml").read_text(encoding="utf-8"))


@pytest.fixture
def config(base_config: dict[str, Any]) -> dict[str, Any]:
    """A copy of :func:`base_config` that a test may change."""
    return copy.deepcopy(base_config)
