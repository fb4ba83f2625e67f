"""Speed of the simulated cell.

Prints, each as median and p99 over many repetitions:

1. rendering one 320x240 GelSight frame (goal <= 4 ms), for no contact, a ball press, the
   embossed card, and the ball with markers;
2. one world step without rendering (goal <= 0.2 ms), with the arm, gripper and fingers moving
   and a ball in the hand;
3. simulated seconds per wall second of a tree of moves and waits (skills, the runner, the
   simulated cell, at 60 Hz on the virtual clock; goal >= 50).

Run: ``python3 bench/sim.py`` (``--quick`` for fewer repetitions).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bt_gripper.app import dry_run  # noqa: E402
from bt_gripper.engine.config import load_config  # noqa: E402
from bt_gripper.engine.loader import TreeLoader  # noqa: E402
from bt_gripper.engine.registry import builtin_registry  # noqa: E402
from bt_gripper.settings import settings_model  # noqa: E402
from drivers import make_robot  # noqa: E402
from drivers.sim import contact  # noqa: E402
from drivers.sim.gelsight import GelSightRenderer, GelSightSimConfig  # noqa: E402

TICK_S = 1 / 60


def _config() -> dict[str, Any]:
    """The default configuration merged with its includes, as a run reads it."""
    return copy.deepcopy(load_config().data)


def _times_ms(fn: Callable[[], Any], repeats: int, warmup: int = 5) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _report(label: str, times_ms: list[float], goal_ms: float | None = None) -> None:
    med = statistics.median(times_ms)
    p99 = float(np.percentile(times_ms, 99))
    goal = ""
    if goal_ms is not None:
        goal = f"   goal <= {goal_ms:g} ms: {'ok' if med <= goal_ms else 'MISSED'}"
    print(f"  {label:<38} median {med:7.3f} ms   p99 {p99:7.3f} ms{goal}")


def bench_render(repeats: int) -> None:
    print("render one 320x240 frame (drivers.sim.gelsight.GelSightRenderer.render)")
    plain = GelSightRenderer(seed=0)
    marked = GelSightRenderer(GelSightSimConfig(markers=True), seed=0)
    cases = {
        "no contact": np.zeros((240, 320), np.float32),
        "ball r=8 mm, 1 mm deep": contact.sphere(8.0, 1.0, (0.5, -0.3)),
        "embossed card, digit face": contact.embossed_card("digits", (1.0, 2.0), 3.0),
    }
    for label, height in cases.items():
        counter = iter(range(10**9))
        _report(label, _times_ms(lambda h=height, c=counter: plain.render(h, frame_number=next(c)),
                                 repeats), goal_ms=4.0)
    ball = cases["ball r=8 mm, 1 mm deep"]
    _report("ball, with markers", _times_ms(lambda: marked.render(ball), repeats), goal_ms=4.0)
    _report("card height map (contact.embossed_card)",
            _times_ms(lambda: contact.embossed_card("digits", (1.0, 2.0), 3.0), repeats))


def bench_step(repeats: int) -> None:
    print("one world step at 60 Hz, no rendering (SimWorld.step)")
    config = _config()
    config["sim"]["scene"] = [{"type": "sphere", "radius_mm": 8.0}]
    robot = make_robot(settings_model().parse(config), now=lambda: 0.0)  # the settings a run checks
    robot.connect()
    world = robot.sim_world
    idle = list(_times_ms(lambda: world.step(TICK_S), repeats))
    _report("idle cell", idle, goal_ms=0.2)

    home = robot.arm.tcp_pose()
    flip = {"arm": False, "gripper": False, "fingers": False}

    def busy() -> None:
        # Re-command whatever has come to rest, so every model integrates in every step.
        if not robot.arm.is_moving():
            flip["arm"] = not flip["arm"]
            robot.arm.move_linear(home._replace(z_mm=150.0 if flip["arm"] else 300.0), 50.0, 200.0)
        if robot.gripper.state().grasp_state.name in ("IDLE", "HOLDING"):
            flip["gripper"] = not flip["gripper"]
            robot.gripper.move(5.0 if flip["gripper"] else 40.0, 20.0)
        if not robot.fingers.is_moving():
            flip["fingers"] = not flip["fingers"]
            robot.fingers.set_targets(left_mm=30.0 if flip["fingers"] else 0.0,
                                      right_deg=40.0 if flip["fingers"] else -40.0)
        world.step(TICK_S)

    _report("all moving, ball held (+ their polls)", _times_ms(busy, repeats), goal_ms=0.2)


TREE = """\
name: moves_and_waits
root:
  sequence:
    children:
      - skill: move_to
        with: {pose: above_bin, speed_mm_s: 200}
      - skill: open_gripper
        with: {width_mm: 60, speed_mm_s: 100}
      - wait: {seconds: 1}
      - skill: move_relative
        with: {dz_mm: 60, speed_mm_s: 50}
      - skill: open_gripper
        with: {width_mm: 20, speed_mm_s: 40}
      - wait: {seconds: 2}
      - skill: set_fingers
        with: {left_mm: 15, right_mm: 0}
      - wait: {seconds: 2}
      - skill: set_fingers
        with: {left_mm: 0, right_mm: 15}
      - skill: move_to
        with: {pose: place_a, speed_mm_s: 200}
      - skill: open_gripper
        with: {width_mm: 60, speed_mm_s: 100}
      - wait: {seconds: 1}
      - skill: move_to
        with: {pose: home, speed_mm_s: 200}
"""


def run_tree(config: dict[str, Any]) -> tuple[float, float, int]:
    """Runs TREE through the engine on the simulated cell; returns (sim s, wall s, ticks)."""
    tree = TreeLoader(builtin_registry(), config).load_text(TREE, "<bench>")
    run = dry_run(tree, config)
    wall0 = time.perf_counter()
    result = run.run()
    wall_s = time.perf_counter() - wall0
    if result.outcome != "success":
        why = result.failure.one_line() if result.failure else result.outcome
        raise RuntimeError(f"bench tree failed: {why}")
    return result.tree_time_s, wall_s, result.ticks


def bench_tree(repeats: int) -> None:
    print("a tree of moves and waits through the engine at 60 Hz (skills, runner, simulated cell)")
    config = _config()
    run_tree(copy.deepcopy(config))  # warm-up: the first run also imports the skills' libraries
    ratios = []
    for _ in range(repeats):
        sim_s, wall_s, ticks = run_tree(copy.deepcopy(config))
        ratios.append(sim_s / wall_s)
    med = statistics.median(ratios)
    print(f"  {sim_s:5.1f} sim s in {ticks} ticks: median {med:8.1f} sim s per wall s "
          f"(min {min(ratios):.1f})   goal >= 50: {'ok' if med >= 50 else 'MISSED'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    n = 100 if args.quick else 500
    bench_render(n)
    bench_step(n * 4)
    bench_tree(3 if args.quick else 7)
    return 0


if __name__ == "__main__":
    sys.exit(main())
