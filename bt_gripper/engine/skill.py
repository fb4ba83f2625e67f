"""The base class of skills: a leaf with a manifest, validated parameters and device access.

A skill subclass sets ``MANIFEST`` and implements the asynchronous lifecycle:

- :meth:`Skill.check_devices` (optional) — called once at setup with the run's robot; raise if
  a device it needs is missing.
- :meth:`Skill.on_start` — sends the command (non-blocking); may return a final status at once.
- :meth:`Skill.on_running` — polls, never blocks; returns RUNNING, SUCCESS or ``self.fail(...)``.
- :meth:`Skill.on_halted` — cancels what :meth:`on_start` started (called when the skill is
  halted while running).

Parameters arrive validated in ``self.params``; ``{key}`` values are read from the blackboard at
start and checked against the manifest then. Blackboard inputs and outputs go through
:meth:`read` / :meth:`write` and the skill's py_trees blackboard client, registered with the
manifest's inputs (READ) and outputs (WRITE) under the tree's ``out:`` renames and subtree
remaps; any other key is an error naming the node and the key.

Own py_trees subclass (of :class:`~bt_gripper.engine.nodes.Leaf`) because a skill needs the run's
devices, config and validated parameters; it catches every exception in its py_trees hooks
(``initialise``/``update``/``terminate``) and records a failure report.
"""

from __future__ import annotations

from typing import Any, ClassVar

from .nodes.base import INVALID, Leaf, Status, has_refs, ref_keys, resolve_refs
from .spec import Manifest


class Skill(Leaf):
    """A registered task behaviour (see the module docstring for the lifecycle).

    Own py_trees subclass because py_trees has no notion of a skill: manifest, validated
    parameters, devices, and a failure report for every exception.
    """

    MANIFEST: ClassVar[Manifest]
    WARM_UP: ClassVar[tuple[str, ...]] = ()
    """Modules the skill imports when it starts that are slow to import (OSQP, SciPy): a
    real-time run imports them in the background after its first tick, while the tick loop
    sleeps, so that neither start-up nor the skill's first tick waits for them."""

    def __init__(
        self,
        name: str,
        *,
        params: dict[str, Any] | None = None,
        inputs: dict[str, str] | None = None,
        outputs: dict[str, str] | None = None,
    ) -> None:
        super().__init__(name)
        m = self.MANIFEST
        self._raw_params = dict(params or {})
        for pname, p in m.params.items():
            if pname not in self._raw_params and not p.required:
                self._raw_params[pname] = p.default
        self.params: dict[str, Any] = {}
        self._inputs = {port: inputs.get(port, p.key) if inputs else p.key for port, p in m.inputs.items()}
        self._outputs = {
            port: outputs.get(port, p.key) if outputs else p.key for port, p in m.outputs.items()
        }
        self._started = False

    # -- for subclasses ---------------------------------------------------------------------
    def check_devices(self, robot: Any) -> None:
        """Check at setup that the devices this skill needs are there (raise if not)."""

    def on_start(self) -> Status | None:
        """Start the work; return None (then :meth:`on_running` is called in the same tick)."""
        return None

    def on_running(self) -> Status:
        raise NotImplementedError

    def on_halted(self) -> None:
        """Cancel what :meth:`on_start` started."""

    @property
    def robot(self) -> Any:
        assert self.ctx is not None
        return self.ctx.robot

    @property
    def config(self) -> dict[str, Any]:
        assert self.ctx is not None
        return self.ctx.config

    @property
    def settings(self) -> Any:
        """The run's checked configuration (``bt_gripper.settings.Settings``: ``settings.mpc``,
        ``settings.skills.NAME``...), checked once per run, never parsed again by a skill."""
        assert self.ctx is not None
        return self.ctx.checked_settings()

    def read(self, port: str, default: Any = None) -> Any:
        """The blackboard value of input ``port`` (under its possibly remapped key)."""
        return self.bb.get(self._inputs[port], default)

    def has(self, port: str) -> bool:
        return self.bb.exists(self._inputs[port])

    def write(self, port: str, value: Any) -> None:
        """Write output ``port`` to the blackboard (under its possibly renamed key)."""
        self.bb.set(self._outputs[port], value)

    def output_key(self, port: str) -> str:
        return self._outputs[port]

    def input_key(self, port: str) -> str:
        return self._inputs[port]

    # -- lifecycle --------------------------------------------------------------------------
    def blackboard_keys(self) -> tuple[set[str], set[str]]:
        """Inputs (READ) and outputs (WRITE) from the manifest, under their resolved keys, and
        the keys of ``{key}`` parameters (READ)."""
        reads = set(self._inputs.values()) | ref_keys(self._raw_params)
        return reads, set(self._outputs.values())

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        if self.ctx is not None:
            self.check_devices(self.ctx.robot)

    def begin(self) -> None:
        assert self.ctx is not None
        self._started = False
        params = {}
        poses = self.ctx.config.get("poses")
        for pname, raw in self._raw_params.items():
            value = resolve_refs(raw, self.bb)
            if has_refs(raw):
                self.MANIFEST.check_at_start(pname, value, poses if isinstance(poses, dict) else None, raw)
            params[pname] = value
        self.params = params
        self.feedback_message = ""

    def poll(self) -> Status:
        if not self._started:
            self._started = True
            status = self.on_start()
            if status is not None:
                return status
        return self.on_running()

    def contain(self, exc: Exception) -> Status:
        """An exception inside the skill: cancel what it started, then fail with a report."""
        if self._started:
            self._started = False
            try:
                self.on_halted()
            except Exception as halt_exc:  # the first exception is the one worth reporting
                exc.__context__ = halt_exc
        return super().contain(exc)

    def end(self, new_status: Status) -> None:
        started, self._started = self._started, False
        if new_status is INVALID and started:
            self.on_halted()
