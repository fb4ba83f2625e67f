"""The run's blackboard: py_trees' blackboard, accessed through py_trees clients.

Our keys are dot paths (``grasp.width_mm``) that each name one entry. py_trees reads a dot in
a name as attribute access (``Client.get("grasp.width_mm")`` would look up key ``grasp``), so
nothing here passes a dotted name to those methods: keys are registered and written under
their absolute name (``register_key("/grasp.width_mm", ...)``, ``setattr(client,
"/grasp.width_mm", v)``), which py_trees stores as the one entry ``/grasp.width_mm`` and reports
to its activity stream; the runner records the ``bb`` events from that stream.

- :class:`KeyAccess` is one node's client, registered with the keys the node declared (READ or
  WRITE). Any other key is an :class:`UndeclaredKeyError` naming the node and the key. A read is
  checked against the client's registration and then taken from the storage, rather than
  through ``Client.__getattr__``: that would push a READ item to the activity stream for every
  read of every tick, which the record does not use and which cost more than the tick itself.
- :class:`Blackboard` is the run's own view (the runner, tests, reports): it reads the storage
  and writes through a client of its own, so its writes reach the record too.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from py_trees import common
from py_trees.blackboard import ActivityType, Client
from py_trees.blackboard import Blackboard as _PyTreesBlackboard

_MISSING = object()
_READ, _WRITE = common.Access.READ, common.Access.WRITE
WRITTEN = (ActivityType.WRITE.value, ActivityType.INITIALISED.value)


class UndeclaredKeyError(LookupError):
    """A node read or wrote a blackboard key it did not declare (manifest, ``check``, ``set``)."""

    def __init__(self, node: str, key: str, access: str) -> None:
        super().__init__(
            f"node '{node}' {access} blackboard key '{key}', which it did not declare "
            f"({'an input or a {key} reference' if access == 'reads' else 'an output'} of its own)"
        )
        self.node, self.key = node, key


class KeyAccess:
    """One node's py_trees blackboard client, registered with the keys the node declared.

    Args:
        node: the node's path (the client's name, and the name in errors).
        reads: keys registered with READ access.
        writes: keys registered with WRITE access (a written key may also be read).
    """

    __slots__ = ("_client", "_readable", "_writable", "node")

    def __init__(self, node: str, reads: Iterable[str] = (), writes: Iterable[str] = ()) -> None:
        self.node = node
        self._client = Client(name=node)
        writes = set(writes)
        reads = set(reads) - writes
        for key in sorted(reads):
            self._client.register_key("/" + key, access=_READ)
        for key in sorted(writes):
            self._client.register_key("/" + key, access=_WRITE)
        # py_trees' own registration sets of the client (a written key may be read too)
        self._readable = self._client.read | self._client.write
        self._writable = self._client.write

    @property
    def client(self) -> Client:
        return self._client

    def get(self, key: str, default: Any = _MISSING) -> Any:
        """The value of ``key``; ``default`` when unset (KeyError without a default)."""
        name = "/" + key
        if name not in self._readable:
            raise UndeclaredKeyError(self.node, key, "reads")
        value = _PyTreesBlackboard.storage.get(name, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise KeyError(key)
            return default
        return value

    def exists(self, key: str) -> bool:
        if "/" + key not in self._readable:
            raise UndeclaredKeyError(self.node, key, "reads")
        return ("/" + key) in _PyTreesBlackboard.storage

    def set(self, key: str, value: Any) -> None:
        name = "/" + key
        if name not in self._writable:
            raise UndeclaredKeyError(self.node, key, "writes")
        setattr(self._client, name, value)


class Blackboard:
    """The run's view of the blackboard (runner, tests, reports); nodes use :class:`KeyAccess`."""

    def __init__(self) -> None:
        self._client: Client | None = None
        self._registered: set[str] = set()

    @staticmethod
    def reset() -> None:
        """Forget every key, client and activity of every tree in this process (py_trees' storage
        is global); a run or a test starts from here."""
        _PyTreesBlackboard.clear()

    def get(self, key: str, default: Any = None) -> Any:
        return _PyTreesBlackboard.storage.get("/" + key, default)

    def exists(self, key: str) -> bool:
        return ("/" + key) in _PyTreesBlackboard.storage

    def set(self, key: str, value: Any) -> None:
        """Write through the run's own client (registered for ``key`` on first use)."""
        name = "/" + key
        client = self._client
        if client is None or client.id() not in _PyTreesBlackboard.clients:
            client = self._client = Client(name="<run>")
            self._registered = set()
        if name not in self._registered:
            client.register_key(name, access=_WRITE)
            self._registered.add(name)
        setattr(client, name, value)

    def __getitem__(self, key: str) -> Any:
        value = _PyTreesBlackboard.storage.get("/" + key, _MISSING)
        if value is _MISSING:
            raise KeyError(key)
        return value

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self.exists(key)

    def raw(self) -> dict[str, Any]:
        """A copy of the storage as py_trees keeps it (keys with a leading slash); cheap."""
        return dict(_PyTreesBlackboard.storage)

    def snapshot(self) -> dict[str, Any]:
        """A copy of every entry, keyed without the leading slash."""
        return {k[1:] if k.startswith("/") else k: v for k, v in sorted(_PyTreesBlackboard.storage.items())}


def enable_activity_stream() -> None:
    """Turn on py_trees' activity stream (drained every tick, so it needs no size limit)."""
    if _PyTreesBlackboard.activity_stream is None:
        _PyTreesBlackboard.enable_activity_stream(maximum_size=2**62)


def drain_writes() -> list[tuple[str, Any]]:
    """(key, value) of every write in the activity stream since the last drain, in order."""
    stream = _PyTreesBlackboard.activity_stream
    if stream is None or not stream.data:
        return []
    items = stream.data
    stream.data = []
    return [
        (item.key[1:] if item.key.startswith("/") else item.key, item.current_value)
        for item in items
        if item.activity_type in WRITTEN
    ]
