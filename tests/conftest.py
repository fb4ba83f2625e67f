"""Shared fixtures: every test starts from a clean py_trees blackboard."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from bt_gripper.blackboard import Blackboard  # noqa: E402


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
