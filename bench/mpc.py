"""Tactile MPC benchmark: update+solve time in closed loop, ours vs a LeTac-style condensed QP.

    python bench/mpc.py [--steps 10000] [--seed 0]

For each plant (stiffness matched, half and twice the model's K_c) it runs ``--steps``
closed-loop ticks at 60 Hz against :class:`~bt_gripper.control.contact_plant.ContactPlant`
(25 Hz frames, WSG goals applied at 25 Hz with a 40 ms lag, 50 px noise), as a series of 2 s
grasps: each starts at first contact (500-2000 px, at rest), the setpoint steps to 4000 or
7000 px after 0.7 s and back after 1.3 s, and the object slips by +-20 um at 1.0 s.

Our controller (:class:`~bt_gripper.control.tactile_mpc.TactileMpc`) drives the plant. Every
tick, the state its solver is handed is also given, in the same process and order, to the
baseline (:class:`~bt_gripper.control.condensed_mpc.CondensedMpcSolver`: the LeTac-MPC build,
condensed over the accelerations, contact area in pixels, warm-started OSQP, every tick
solved by OSQP) at the same horizon. Printed per plant: update+solve median / p99 / max for
both and their ratio, OSQP iterations, fallbacks (a solve that is not SOLVED), re-solves of
plans that failed the optimality (duality-gap) check, the solution
paths, how far each first acceleration is from the exact optimum, and the grasp quality. Goals (issue 4):
ours median <= 100 us, p99 <= 500 us, zero fallbacks, faster than the baseline.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import osqp  # noqa: E402

from bt_gripper.control.condensed_mpc import CondensedMpcSolver  # noqa: E402
from bt_gripper.control.contact_plant import ContactPlant, PlantParams  # noqa: E402
from bt_gripper.control.mpc_config import MpcConfig  # noqa: E402
from bt_gripper.control.mpc_plan import MpcPlan  # noqa: E402
from bt_gripper.control.mpc_solver import TactileMpcSolver  # noqa: E402
from bt_gripper.control.tactile_mpc import TactileMpc  # noqa: E402

DT_S = 1.0 / 60.0
EPISODE_S = 2.0
EXACT_EVERY = 10


@dataclass
class Timings:
    """Per-solve records of one formulation."""

    ns: list[int] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    first_accel: list[float] = field(default_factory=list)
    paths: dict[str, int] = field(default_factory=dict)
    failures: int = 0

    def add(self, elapsed_ns: int, plan: MpcPlan) -> None:
        self.ns.append(elapsed_ns)
        self.paths[plan.path] = self.paths.get(plan.path, 0) + 1
        if plan.path != "closed_form":
            self.iterations.append(plan.iterations)
        self.first_accel.append(float(plan.accel_mm_s2[0]) if plan.ok else float("nan"))
        self.failures += 0 if plan.ok else 1


class SideBySide:
    """Stands in for the MPC's solver: times ours, then the baseline on the same state.

    Every ``EXACT_EVERY``-th state is also solved to near machine precision (the condensed
    form at eps 1e-9), untimed, to measure how far each answer's first input is from the
    true optimum.
    """

    def __init__(self, ours: TactileMpcSolver, baseline: CondensedMpcSolver,
                 exact: CondensedMpcSolver) -> None:
        self.ours, self.baseline, self.exact = ours, baseline, exact
        self.model = ours.model
        self.ours_t, self.base_t = Timings(), Timings()
        self.errors: tuple[list[float], list[float]] = ([], [])
        self.side_ns = 0   # time spent on the baseline and the exact solves, not ours
        self._calls = 0

    def predict(self, *args: float | np.ndarray) -> np.ndarray:
        return self.ours.predict(*args)  # type: ignore[arg-type]

    def solve(self, c: float, p: float, v: float, target: float | None = None) -> MpcPlan:
        start = time.perf_counter_ns()
        plan = self.ours.solve(c, p, v, target)
        middle = time.perf_counter_ns()
        base = self.baseline.solve(c, p, v, target)
        end = time.perf_counter_ns()
        self.ours_t.add(middle - start, plan)
        self.base_t.add(end - middle, base)
        self.side_ns += end - middle
        self._calls += 1
        if self._calls % EXACT_EVERY == 0:
            exact = self.exact.solve(c, p, v, target)
            self.side_ns += time.perf_counter_ns() - end
            if exact.ok and plan.ok and base.ok:
                self.errors[0].append(abs(plan.accel_mm_s2[0] - exact.accel_mm_s2[0]))
                self.errors[1].append(abs(base.accel_mm_s2[0] - exact.accel_mm_s2[0]))
        return plan


def run_plant(config: MpcConfig, stiffness_factor: float, steps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    side = SideBySide(TactileMpcSolver(config), CondensedMpcSolver(config),
                      CondensedMpcSolver(config, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000))
    mpc = TactileMpc(config, solver=side)  # type: ignore[arg-type]
    stiffness = config.k_c_px_per_mm * stiffness_factor
    tick_ns: list[int] = []
    reach_s: list[float] = []
    in_band = total_band = fallbacks = 0
    min_area = np.inf
    done = 0
    episode = 0
    while done < steps:
        start_px = float(rng.uniform(500.0, 2000.0))
        params = PlantParams(stiffness_px_per_mm=stiffness, lag_s=0.04, noise_px=50.0)
        plant = ContactPlant(params, width_mm=30.0 - start_px / stiffness,
                             seed=seed * 1000 + episode)
        mpc.reset(width_mm=plant.width_mm, contact_area_px=start_px)
        step_target = float(rng.choice([4000.0, 7000.0]))
        slip_mm = float(rng.choice([-0.02, 0.02]))
        seen, reached = -1, None
        for k in range(round(EPISODE_S / DT_S)):
            if done >= steps:
                break
            t = k * DT_S
            mpc.c_desired_px = step_target if 0.7 <= t < 1.3 else config.c_desired_px
            if abs(t - 1.0) < DT_S / 2:
                plant.params = replace(params,
                                       contact_width_mm=params.contact_width_mm + slip_mm)
            frame = plant.latest_frame()
            area, age = None, 0.0
            if frame is not None and frame.frame_number != seen:
                seen = frame.frame_number
                area, age = frame.contact_area_px, plant.time_s - frame.timestamp_s
            side_before = side.side_ns
            begin = time.perf_counter_ns()
            step = mpc.step(contact_area_px=area, area_age_s=age, width_mm=plant.width_mm)
            # The baseline's and the exact solves run inside the tick; they are not ours.
            tick_ns.append(time.perf_counter_ns() - begin - (side.side_ns - side_before))
            plant.set_goal(step.goal.width_mm, step.goal.speed_mm_s)
            plant.step(DT_S)
            done += 1
            true_px = plant.true_area_px
            min_area = min(min_area, true_px)
            inside = abs(true_px / mpc.c_desired_px - 1.0) <= 0.05
            if reached is None and inside and t < 0.7:
                reached = plant.time_s
            if 0.5 <= t < 0.7 or 1.2 <= t < 1.3 or t >= 1.8:
                total_band += 1
                in_band += inside
        fallbacks += mpc.stats.fallbacks
        if reached is not None:
            reach_s.append(reached)
        episode += 1

    ours, base = side.ours_t, side.base_t
    print(f"\nplant stiffness {stiffness_factor:g} x K_c: {done} steps, {episode} grasps")
    retries = side.ours.gap_retries
    for name, timing, extra in (("ours (flat QP + closed form)", ours,
                                 f"fallbacks {fallbacks}, optimality re-solves {retries}"),
                                ("LeTac-style condensed", base,
                                 f"failed solves {base.failures}")):
        us = np.array(timing.ns) / 1e3
        its = np.array(timing.iterations) if timing.iterations else np.zeros(1)
        print(f"  {name:30s} update+solve median {np.median(us):7.1f} us  p99 "
              f"{np.percentile(us, 99):7.1f} us  max {us.max():8.1f} us | OSQP iterations "
              f"median {np.median(its):.0f} p99 {np.percentile(its, 99):.0f} max {its.max():.0f}"
              f" | {extra}")
        print(f"  {'':30s} paths {dict(sorted(timing.paths.items()))}")
    ours_us, base_us = np.array(ours.ns) / 1e3, np.array(base.ns) / 1e3
    print(f"  ratio baseline / ours: median {np.median(base_us) / np.median(ours_us):.1f}x, "
          f"p99 {np.percentile(base_us, 99) / np.percentile(ours_us, 99):.1f}x")
    tick_us = np.array(tick_ns) / 1e3
    print(f"  our whole tick (estimate + solve + goal): median {np.median(tick_us):.1f} us, "
          f"p99 {np.percentile(tick_us, 99):.1f} us")
    ours_err, base_err = (np.array(e) for e in side.errors)
    print(f"  first input vs the exact optimum ({len(ours_err)} states, every {EXACT_EVERY}th): "
          f"ours median {np.median(ours_err):.4f} p99 {np.percentile(ours_err, 99):.3f} max "
          f"{ours_err.max():.3f}; baseline median {np.median(base_err):.4f} p99 "
          f"{np.percentile(base_err, 99):.3f} max {base_err.max():.3f} mm/s^2")
    print(f"  grasp: first within 5 % after {np.median(reach_s):.2f} s median "
          f"({max(reach_s):.2f} s worst, {len(reach_s)}/{episode} grasps), "
          f"{100 * in_band / max(total_band, 1):.1f} % of settled ticks within 5 %, "
          f"min contact {min_area:.0f} px, stiffness ratio learned {mpc.stiffness_ratio:.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10000, help="closed-loop ticks per plant")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from bt_gripper.engine.config import load_config

    config = load_config().settings.mpc  # the shipped configuration: Table II and its set-point
    print(f"tactile MPC bench: N={config.horizon}, dt=1/{config.rate_hz:g} s, Table II weights;"
          f" Python {platform.python_version()}, osqp {osqp.__version__}, numpy "
          f"{np.__version__}, {platform.processor() or platform.machine()}")
    for factor in (1.0, 0.5, 2.0):
        run_plant(config, factor, args.steps, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
