"""Dry runs for tests: load a tree, tick it one tick at a time, look at nodes and the blackboard.

    run = DryRun.from_text(TREE, registry=reg)
    assert run.tick() is RUNNING
    assert run.status("grasp/mpc_grasp") is RUNNING
    run.run_until("lift", SUCCESS, max_ticks=600)
    assert run.bb["grasp.width_mm"] == pytest.approx(12.0, abs=0.5)

Everything runs on a virtual clock through the same :class:`~bt_gripper.engine.runner.Runner` as a
real run, so what passes here is what the command line does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from py_trees import behaviour, common

from .blackboard import Blackboard
from .clock import VirtualClock
from .loader import LoadedTree, TreeLoader
from .nodes.base import FAILURE, RUNNING, SUCCESS
from .records import Recorder
from .registry import Registry, builtin_registry
from .runner import Runner, RunResult

Status = common.Status


class TickLimitError(AssertionError):
    """``run_until`` reached its tick limit before the node reached the status."""


class DryRun:
    """A tree under test, stepped tick by tick on a virtual clock.

    Args:
        tree: a loaded tree.
        config: the configuration (plain dict).
        settings: its checked settings (None: checked from ``config`` when a node first asks).
        robot: the device bundle, e.g. the simulated cell (None for device-free trees).
        recorder: where events go (default: all kept in memory, see :attr:`events`).
    """

    def __init__(
        self,
        tree: LoadedTree,
        *,
        config: dict[str, Any] | None = None,
        settings: Any = None,
        robot: Any = None,
        clock: VirtualClock | None = None,
        recorder: Recorder | None = None,
        max_seconds: float | None = None,
    ) -> None:
        self.tree = tree
        self.runner = Runner(
            tree,
            config=config,
            settings=settings,
            robot=robot,
            clock=clock,
            recorder=recorder or Recorder(keep_in_memory=True),
            max_seconds=max_seconds,
        )
        self.runner.setup()

    @classmethod
    def from_text(
        cls,
        text: str,
        *,
        registry: Registry | None = None,
        config: dict[str, Any] | None = None,
        base_dir: Path | None = None,
        **kwargs: Any,
    ) -> DryRun:
        reg = registry if registry is not None else builtin_registry()
        tree = TreeLoader(reg, config or {}).load_text(text, "<test>", base_dir)
        return cls(tree, config=config, **kwargs)

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        *,
        registry: Registry | None = None,
        config: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> DryRun:
        reg = registry if registry is not None else builtin_registry()
        tree = TreeLoader(reg, config or {}).load(path)
        return cls(tree, config=config, **kwargs)

    # -- stepping ---------------------------------------------------------------------------
    def tick(self, n: int = 1) -> Status:
        """Tick ``n`` times (stopping early if the root finishes); the root's status."""
        status = self.root.status
        for _ in range(n):
            status = self.runner.step()
            if status is not RUNNING:
                break
        return status

    def run_until(
        self, node: str | None = None, status: Status = SUCCESS, *, max_ticks: int = 100_000
    ) -> int:
        """Tick until ``node`` (default: the root) has ``status``; returns the ticks taken.

        Raises:
            TickLimitError: when ``max_ticks`` pass first, or the root finishes otherwise.
        """
        target = self.node(node) if node else self.root
        for n in range(1, max_ticks + 1):
            root_status = self.runner.step()
            if target.status is status:
                return n
            if root_status is not RUNNING:
                raise TickLimitError(
                    f"the tree finished {root_status.name} before "
                    f"'{node or 'root'}' reached {status.name} (tick {self.ticks}) "
                    f"[{self.failure_line()}]"
                )
        raise TickLimitError(
            f"'{node or 'root'}' did not reach {status.name} in {max_ticks} ticks "
            f"(it is {target.status.name}: {target.feedback_message})"
        )

    def run(self, max_ticks: int = 100_000) -> RunResult:
        """Tick until the root finishes or ``max_ticks``; then halt and safe-stop like a real run."""
        for _ in range(max_ticks):
            if self.runner.step() is not RUNNING or self.runner.ctx.device_fault is not None:
                break
        return self.finish()

    def halt(self) -> RunResult:
        """Stop now: halt the running nodes and safe-stop the robot."""
        self.runner.request_stop("halted by the test")
        return self.finish()

    def finish(self) -> RunResult:
        return self.runner.finish()

    # -- looking ----------------------------------------------------------------------------
    @property
    def root(self) -> behaviour.Behaviour:
        return self.tree.root

    def node(self, name_or_path: str) -> behaviour.Behaviour:
        return self.tree.find(name_or_path)

    def status(self, name_or_path: str | None = None) -> Status:
        return (self.node(name_or_path) if name_or_path else self.root).status

    def feedback(self, name_or_path: str) -> str:
        return str(self.node(name_or_path).feedback_message)

    @property
    def bb(self) -> Blackboard:
        return self.runner.blackboard

    @property
    def time(self) -> float:
        return float(self.runner.clock.now())

    @property
    def ticks(self) -> int:
        return self.runner.ticks

    @property
    def events(self) -> list[dict[str, Any]]:
        return self.runner.recorder.events

    def failure_line(self) -> str:
        failures = self.runner.ctx.failures
        return failures[-1].one_line() if failures else "no failure noted"


__all__ = ["FAILURE", "RUNNING", "SUCCESS", "DryRun", "TickLimitError"]
