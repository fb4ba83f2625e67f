"""Helpers for tests that talk to fake device peers in other threads."""

from __future__ import annotations

import time
from collections.abc import Callable


class Clock:
    """Virtual tree time for drivers' timestamps: set ``t`` by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def eventually(predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    """Polls a condition that other threads make true (a driver's reader, a fake peer)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()
