"""The tactile MPC's optimisation: closed form vs OSQP, constraints, failures, config."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bt_gripper.control.condensed_mpc import CondensedMpcSolver
from bt_gripper.control.mpc_config import MpcConfig, MpcLimits, SolverSettings
from bt_gripper.control.mpc_solver import TactileMpcSolver
from bt_gripper.engine.config import load_config
from bt_gripper.errors import ConfigFieldError

TIGHT = SolverSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000)
C_DESIRED_PX = 5500.0  # Table II


@pytest.fixture(scope="module")
def config() -> MpcConfig:
    return MpcConfig(c_desired_px=C_DESIRED_PX)


@pytest.fixture(scope="module")
def solver(config: MpcConfig) -> TactileMpcSolver:
    return TactileMpcSolver(config)


@pytest.fixture(scope="module")
def tight(config: MpcConfig) -> TactileMpcSolver:
    return TactileMpcSolver(config.model_copy(update={"solver": TIGHT}))


def cost(config: MpcConfig, solver: TactileMpcSolver, state: tuple[float, float, float],
         accel: np.ndarray) -> float:
    """The paper's eq. 2 in pixels, evaluated by simulating the model."""
    states = solver.predict(*state, accel)
    weights = np.ones(config.horizon)
    weights[-1] = config.terminal_weight
    error_c = states[:, 0] - config.c_desired_px
    return float(np.sum(weights * (config.q_c * error_c**2 + config.q_v * states[:, 2] ** 2))
                 + config.q_a * np.sum(accel**2))


INTERIOR_STATES = [(5400.0, 30.0, 0.0), (5500.0, 30.0, 0.0), (5000.0, 30.0, -0.3),
                   (5600.0, 12.0, 0.1), (5450.0, 60.0, 0.05)]
ACTIVE_STATES = [(1250.0, 30.0, 0.0), (8000.0, 30.0, 0.5), (0.0, 40.0, 0.0),
                 (5500.0, 30.0, -8.0)]


@pytest.mark.parametrize("state", INTERIOR_STATES)
def test_closed_form_is_the_constrained_optimum(solver, tight, state):
    plan = solver.solve(*state)
    reference = tight.solve_qp(*state)
    assert plan.path == "closed_form" and plan.iterations == 0
    assert reference.ok
    np.testing.assert_allclose(plan.accel_mm_s2, reference.accel_mm_s2, atol=1e-3)


@pytest.mark.parametrize("state", INTERIOR_STATES)
def test_closed_form_is_stationary(config, solver, state):
    plan = solver.solve(*state)
    base = cost(config, solver, state, plan.accel_mm_s2)
    rng = np.random.default_rng(1)
    for _ in range(5):
        nudge = rng.normal(0.0, 1e-3, config.horizon)
        assert cost(config, solver, state, plan.accel_mm_s2 + nudge) >= base - 1e-6


@pytest.mark.parametrize("state", ACTIVE_STATES)
def test_active_limits_go_through_osqp_and_hold(config, solver, state):
    plan = solver.solve(*state)
    limits = config.limits
    assert plan.path in ("osqp", "osqp_condensed") and plan.ok
    assert np.all(np.abs(plan.accel_mm_s2) <= limits.accel_max_mm_s2)
    predicted = solver.predict(*state, plan.accel_mm_s2)
    assert np.all(np.abs(predicted[:, 2]) <= limits.speed_max_mm_s + 0.05)
    assert np.all(predicted[:, 1] >= limits.width_min_mm - 0.05)


@pytest.mark.parametrize("state", ACTIVE_STATES)
def test_osqp_answer_matches_the_condensed_formulation(config, solver, state):
    """Both formulations are the same problem: at a tight tolerance they agree."""
    condensed = CondensedMpcSolver(config, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000)
    ours = solver.solve(*state)
    theirs = condensed.solve(*state)
    assert theirs.ok
    assert abs(ours.accel_mm_s2[0] - theirs.accel_mm_s2[0]) < 0.05 * config.limits.accel_max_mm_s2
    ours_cost = cost(config, solver, state, ours.accel_mm_s2)
    theirs_cost = cost(config, solver, state, theirs.accel_mm_s2)
    assert ours_cost <= theirs_cost * 1.01


def test_plan_states_follow_the_model(solver):
    plan = solver.solve(5200.0, 30.0, 0.0)
    np.testing.assert_allclose(plan.states, solver.predict(5200.0, 30.0, 0.0,
                                                           plan.accel_mm_s2), atol=1e-6)


def test_closing_grows_the_contact(solver):
    """Below the setpoint the plan closes (v < 0, the paper's opening-positive convention)."""
    plan = solver.solve(3000.0, 30.0, 0.0)
    assert plan.accel_mm_s2[0] < 0.0
    assert plan.states[-1, 1] < 30.0 and plan.states[-1, 0] > 3000.0


def test_target_override(solver):
    low = solver.solve(5500.0, 30.0, 0.0, c_desired_px=4000.0)
    assert low.accel_mm_s2[0] > 0.0   # too much contact for that target: open


@pytest.mark.parametrize("state", [(5500.0, 67.9, 5.0), (5500.0, 75.0, 0.0),
                                   (5500.0, 0.05, -9.9)])
def test_infeasible_states_fail_without_a_plan(solver, state):
    plan = solver.solve(*state)
    assert not plan.ok and plan.path == "failed"
    assert "infeasible" in plan.status
    assert not np.any(plan.accel_mm_s2)


class _Garbage:
    """What OSQP returns when it stops unconverged: x full of 2143289344.0."""

    info = SimpleNamespace(status_val=7, status="maximum iterations reached", iter=4000)
    x = np.full(30, 2143289344.0)


def test_unconverged_flat_solve_is_retried_condensed(config, monkeypatch):
    solver = TactileMpcSolver(config)
    monkeypatch.setattr(solver._qp, "solve", lambda raise_error=False: _Garbage())
    plan = solver.solve_qp(3000.0, 30.0, 0.0)
    assert plan.ok and plan.path == "osqp_condensed"
    assert np.all(np.abs(plan.accel_mm_s2) <= config.limits.accel_max_mm_s2)
    assert plan.iterations > 4000


def test_garbage_is_never_a_plan(config, monkeypatch):
    solver = TactileMpcSolver(config)
    monkeypatch.setattr(solver._qp, "solve", lambda raise_error=False: _Garbage())
    monkeypatch.setattr(solver._condensed._qp, "solve", lambda raise_error=False: _Garbage())
    plan = solver.solve_qp(3000.0, 30.0, 0.0)
    assert not plan.ok and plan.status == "maximum iterations reached"
    assert not np.any(plan.accel_mm_s2)


@pytest.mark.parametrize(("section", "key"), [
    ({"horizon": 0}, "mpc.horizon"),
    ({"horizon": 2.5}, "mpc.horizon"),
    ({"q_c": -1}, "mpc.q_c"),
    ({"rate_hz": "fast"}, "mpc.rate_hz"),
    ({"limits": {"speed_mm_s": -3}}, "mpc.limits.speed_mm_s"),
    ({"limits": {"width_mm": [68, 0]}}, "mpc.limits.width_mm"),
    ({"limits": {"width_mm": [-1, 60]}}, "mpc.limits.width_mm"),
    ({"solver": {"polishing": "yes"}}, "mpc.solver.polishing"),
    ({"horizn": 30}, "mpc.horizn"),
    ({"goal_lookahead_s": 1.0}, "mpc.goal_lookahead_s"),
    ({"adaptation": {"rate": 0}}, "mpc.adaptation.rate"),
])
def test_bad_config_names_the_key(section, key):
    with pytest.raises(ConfigFieldError) as info:
        MpcConfig.parse({"c_desired_px": C_DESIRED_PX, **section}, "mpc")
    assert info.value.key == key


def test_the_set_point_has_no_default_in_code():
    with pytest.raises(ConfigFieldError) as info:
        MpcConfig.parse({}, "mpc")
    assert info.value.key == "mpc.c_desired_px" and "missing" in info.value.message


def test_the_shipped_configuration_is_table_ii():
    config = load_config().settings.mpc
    assert (config.c_desired_px, config.q_a, config.q_c, config.q_v, config.terminal_weight,
            config.horizon, config.k_c_px_per_mm, config.rate_hz) == (
        5500.0, 1.0, 1.0, 2.0, 10.0, 30, 50000.0, 60.0)
    assert config.dt_s == pytest.approx(1 / 60)
    assert config.limits == MpcLimits()


def _polish_without_active_set() -> None:
    import osqp
    import scipy.sparse as sparse

    qp = osqp.OSQP()
    qp.setup(sparse.csc_matrix(np.eye(2)), np.ones(2), sparse.csc_matrix(np.eye(2)), -10 * np.ones(2),
             10 * np.ones(2), verbose=False, polishing=True)
    assert qp.solve(raise_error=False).info.status == "solved"


def test_osqp_polish_prints_nothing_under_the_quiet_guard(capfd: pytest.CaptureFixture[str]) -> None:
    from bt_gripper.control.mpc_solver import _osqp_polish_quiet

    _polish_without_active_set()  # OSQP 1.x prints from C here (osqp/osqp#785)
    assert "Polishing not needed" in capfd.readouterr().out  # the bug is still there to guard
    print("before", flush=True)
    with _osqp_polish_quiet():
        _polish_without_active_set()
        print("meanwhile")
    print("after", flush=True)
    assert capfd.readouterr().out == "before\nmeanwhile\nafter\n"


def test_the_solvers_polish_retry_prints_nothing(config, capfd, monkeypatch) -> None:
    solver = TactileMpcSolver(config)
    monkeypatch.setattr(TactileMpcSolver, "_certified", lambda self, z, x, y: False)  # every answer retried
    for state in INTERIOR_STATES + ACTIVE_STATES:  # interior: no active set for the polish
        solver.solve_qp(*state)
    assert solver.gap_retries >= len(INTERIOR_STATES + ACTIVE_STATES)
    assert capfd.readouterr().out == ""
