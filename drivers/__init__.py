"""Device layer of bt-gripper: interfaces (drivers.base), the safety layer and the backends.

``make_robot(settings, now=...)`` builds the configured backend (``backend: sim | real``) and
wraps it in the one safety layer; see :mod:`drivers.factory`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from drivers.base import Robot

__all__ = ["make_robot"]


def make_robot(settings: Any, *, now: Callable[[], float]) -> Robot:
    """Builds the Robot of ``settings.backend`` (checked settings, or a plain config mapping);
    see :func:`drivers.factory.make_robot`."""
    # Imported here so that `import drivers.base` stays light (no backend, no numpy work).
    from drivers.factory import make_robot as _make_robot

    return _make_robot(settings, now=now)
