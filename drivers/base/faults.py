"""How a device driver reports its own faults to the Robot's listeners."""

from __future__ import annotations

import logging

from .robot import EventListener

log = logging.getLogger(__name__)


class FaultReporter:
    """Mixin of the real drivers: delivers ``{"kind": "fault", ...}`` events to listeners."""

    name: str

    def add_fault_listener(self, listener: EventListener) -> None:
        """Adds a receiver of this device's fault events (called from driver threads)."""
        self.__dict__.setdefault("_fault_listeners", []).append(listener)

    def report_fault(self, fault: str, detail: str) -> None:
        """Sends a fault event to every listener; a failing listener is logged, not raised."""
        event = {"kind": "fault", "device": self.name, "fault": fault, "detail": detail}
        for listener in list(self.__dict__.get("_fault_listeners", ())):
            try:
                listener(event)
            except Exception:
                log.exception("fault listener failed on %r", event)
