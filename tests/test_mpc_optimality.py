"""Every plan the MPC solver accepts is a real optimum: its cost within 1e-3 (relative) of the
exact optimum, also for a reused, warm-started OSQP instance after unrelated states; and the
solution paths are counted as what they are."""

from __future__ import annotations

import numpy as np
import pytest

from bt_gripper.control.condensed_mpc import CondensedMpcSolver
from bt_gripper.control.mpc_config import MpcConfig
from bt_gripper.control.mpc_plan import MpcPlan
from bt_gripper.control.mpc_solver import TactileMpcSolver
from bt_gripper.control.tactile_mpc import TactileMpc


def mpc_cost(config: MpcConfig, plan: MpcPlan, target_px: float) -> float:
    """The whole MPC cost of a plan (eq. 2), from its accelerations and predicted states."""
    factor = np.ones(config.horizon)
    factor[-1] = config.terminal_weight
    c, v = plan.states[:, 0], plan.states[:, 2]
    return float(np.sum(factor * (config.q_c * (c - target_px) ** 2 + config.q_v * v**2))
                 + config.q_a * np.sum(plan.accel_mm_s2**2))


@pytest.fixture(scope="module")
def exact() -> CondensedMpcSolver:
    return CondensedMpcSolver(MpcConfig(c_desired_px=5500.0), eps_abs=1e-9, eps_rel=1e-9, max_iter=200_000)


def states(seed: int, count: int) -> list[tuple[float, float, float]]:
    """States near the setpoint (small optimal costs) and far from it, many with a limit
    active, in an order that jumps between unrelated ones."""
    rng = np.random.default_rng(seed)
    target = MpcConfig(c_desired_px=5500.0).c_desired_px
    out = []
    for _ in range(count):
        near = rng.random() < 0.6
        c = target + (rng.normal(0, 150) if near else rng.uniform(-5000, 5000))
        v = rng.choice([rng.uniform(-10, 10), rng.choice([-9.9, 9.9])])
        p = rng.choice([rng.uniform(2, 66), rng.uniform(0.0, 1.0), rng.uniform(67.0, 68.0)])
        out.append((float(c), float(p), float(v)))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_every_accepted_plan_is_within_1e3_of_the_optimum(exact, seed):
    config = MpcConfig(c_desired_px=5500.0)
    solver = TactileMpcSolver(config)  # one instance: every solve is warm-started
    checked = 0
    for c, p, v in states(seed, 200):
        plan = solver.solve(c, p, v)
        if not plan.ok:
            continue  # a failed solve is a fallback, not an accepted plan
        best = exact.solve(c, p, v)
        if not best.ok:
            continue  # no plan keeps every limit from there (e.g. too fast near the end stop)
        ours, optimum = mpc_cost(config, plan, config.c_desired_px), mpc_cost(
            config, best, config.c_desired_px)
        assert ours <= optimum * (1 + 1e-3) + 1e-6, (plan.path, c, p, v, ours / optimum)
        checked += plan.path != "closed_form"
    assert checked > 30  # the OSQP path was exercised, not only the closed form


def test_warm_start_after_an_unrelated_state_is_still_optimal(exact):
    config = MpcConfig(c_desired_px=5500.0)
    solver = TactileMpcSolver(config)
    for before in [(1000.0, 40.0, -10.0), (9000.0, 5.0, 10.0), (5500.0, 67.9, 9.9)]:
        solver.solve_qp(*before)
        state = (5520.0, 30.0, 9.8)  # near the setpoint, speed limit about to bind
        plan = solver.solve_qp(*state)
        best = exact.solve(*state)
        assert plan.ok and best.ok
        assert mpc_cost(config, plan, 5500.0) <= mpc_cost(config, best, 5500.0) * (1 + 1e-3) + 1e-6


class _CondensedOnly:
    """A solver whose every plan comes from the condensed path."""

    def __init__(self, config: MpcConfig) -> None:
        self.inner = TactileMpcSolver(config)

    def solve(self, *args: float) -> MpcPlan:
        plan = self.inner.solve(*args)
        return MpcPlan(plan.accel_mm_s2, plan.states, True, "osqp_condensed", plan.status, 7)

    def predict(self, *args: object) -> object:
        return self.inner.predict(*args)


def test_condensed_solves_are_counted_as_condensed():
    mpc = TactileMpc(MpcConfig(c_desired_px=5500.0), solver=_CondensedOnly(MpcConfig(c_desired_px=5500.0)))  # type: ignore[arg-type]
    mpc.reset(width_mm=30.0, contact_area_px=3000.0)
    for _ in range(3):
        mpc.step(width_mm=30.0)
    assert mpc.stats.condensed == 3 and mpc.stats.closed_form == 0 and mpc.stats.osqp == 0
