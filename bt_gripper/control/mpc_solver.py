"""The tactile MPC's optimisation (paper eq. 2-5): exact closed form first, OSQP when needed.

Problem, over the accelerations ``a_0 .. a_{N-1}`` from the current state ``s_0 = [c_0, p_0, v_0]``::

    min  sum_{k=1}^{N-1} e_k' Q e_k  +  P e_N' Q e_N  +  Q_a sum_k a_k^2
    s.t. the model of eq. 1, |a_k| <= a_max, |v_k| <= v_max, p_min <= p_k <= p_max (k = 1..N)

with ``e_k = [c_k - c_desired, v_k]`` and ``Q = diag(Q_c, Q_v)`` (the stage term of the current
state ``e_0`` is a constant and is dropped).

**Formulation.** The contact area is a flat output of eq. 1: ``c_1 = c_0 - K_c dt v_0`` is fixed
by the current state, and every later quantity is a banded linear function of the predicted
areas ``c_2 .. c_{N+1}``, which are the decision variables here::

    v_k = (c_k - c_{k+1}) / (K_c dt)
    a_k = (2 c_{k+1} - c_k - c_{k+2}) / (K_c dt^2)
    p_k = p_0 + ((c_0 - c_k) + (c_1 - c_{k+1})) / (2 K_c)

This is the same problem as the condensed one over the accelerations (an invertible change of
variables), but its Hessian is pentadiagonal with a condition number of about 2e3 instead of
2.7e7 (Table II weights), and every constraint row has at most three non-zeros. OSQP then
reaches the optimum to its default tolerance in a few tens of iterations, where it stalls far
from it on the condensed or state-stacked forms. Contact areas are in ``area_unit_px``.

**Solution path per call.**

1. The unconstrained optimum is linear in ``[c_0, p_0, v_0, c_desired]``: its gain (the
   accelerations and the whole predicted trajectory) is precomputed, so one small matrix
   product gives the plan. If the plan satisfies every box limit it *is* the constrained
   optimum (the problem is convex) and no solver is called (``path="closed_form"``).
2. Otherwise OSQP, set up once, solves the QP; each call updates only ``q``, ``l`` and ``u``.
   The status is always checked, because a failed OSQP solve returns finite garbage
   (2143289344.0 in every entry), not NaN (``path="osqp"``).
3. If that OSQP run stops unconverged (iteration limit), the same problem in the condensed
   form over the accelerations (:class:`~bt_gripper.control.condensed_mpc.CondensedMpcSolver`,
   also set up once) is tried: when the acceleration limit binds over long stretches of the
   horizon (e.g. taking over a gripper that closes fast), its identity constraint rows suit
   OSQP better than the flat form's difference rows (``path="osqp_condensed"``). An
   infeasible problem, or a second failure, gives ``path="failed"``.

**Every accepted OSQP plan is certified optimal.** OSQP's "solved" only means its residuals
are below ``eps_abs``/``eps_rel``; a warm-started instance can stop there with a cost several
times the optimum when the optimum itself is small (near the setpoint). Each OSQP answer is
therefore checked with a duality gap: for the problem's strictly convex Hessian ``H`` and any
dual vector ``w``, ``g(w) = -(q + A'w)' H^-1 (q + A'w) / 2 - u'max(w, 0) - l'min(w, 0)`` is a
lower bound on the optimum, so ``cost(x) - g(w) <= OPTIMALITY_GAP * g(w)`` proves the plan's
cost within that fraction of the exact optimum (both costs with the constant term of the
state, i.e. the whole MPC cost). The condensed form has the same constraint rows in the same
physical units and the same objective, so its duals are checked the same way. A plan that
fails the check is solved again with tighter tolerances (``GAP_RETRY_EPS``); if it still
fails, the next formulation is tried, and then the tick falls back (``path="failed"``).
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from .condensed_mpc import CondensedMpcSolver
from .contact_model import STATE_DIM, ContactModel
from .mpc_config import MpcConfig
from .mpc_plan import MpcPlan, failed_plan

log = logging.getLogger(__name__)

_FEASIBLE_SLACK = 1e-9  # bound violation below this is rounding, not an active constraint
OPTIMALITY_GAP = 1e-3  # an accepted plan's cost is within this fraction of the optimum
GAP_RETRY_EPS = 1e-7  # OSQP tolerances of the re-solve of a plan that failed the gap check
_INFEASIBLE = {
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE,
}



_OSQP_POLISH_NOTE = "Polishing not needed - no active set detected at optimal point"


@contextlib.contextmanager
def _osqp_polish_quiet() -> Iterator[None]:
    """OSQP's polish note kept off standard output for the block.

    OSQP 1.x writes "Polishing not needed - no active set detected at optimal point" to
    ``sys.stdout`` whenever a polish finds no active constraint, whatever ``verbose`` says
    (osqp/osqp#785, open); a run's output is the project's. Anything else written meanwhile
    (another thread) is passed on afterwards.
    """
    caught = io.StringIO()
    with contextlib.redirect_stdout(caught):
        yield
    rest = "".join(line for line in caught.getvalue().splitlines(keepends=True)
                   if line.strip() != _OSQP_POLISH_NOTE)
    if rest:
        sys.stdout.write(rest)


@dataclass(frozen=True)
class _FlatMaps:
    """Linear maps from the full area sequence ``[c_0 .. c_{N+1}]`` (scaled units)."""

    area: sp.csr_matrix  # c_1 .. c_N
    speed: sp.csr_matrix  # v_1 .. v_N
    accel: sp.csr_matrix  # a_0 .. a_{N-1}
    width: sp.csr_matrix  # p_k - p_0, k = 1..N


def _flat_maps(horizon: int, k_c: float, dt_s: float) -> _FlatMaps:
    n_full = horizon + 2
    rows = np.arange(horizon)
    area = np.zeros((horizon, n_full))
    area[rows, rows + 1] = 1.0
    diff = np.zeros((horizon + 1, n_full))  # c_k - c_{k+1}, k = 0..N
    diff[np.arange(horizon + 1), np.arange(horizon + 1)] = 1.0
    diff[np.arange(horizon + 1), np.arange(1, horizon + 2)] = -1.0
    speed_all = diff / (k_c * dt_s)  # v_0 .. v_N
    width = np.zeros((horizon, n_full))
    width[:, 0] = width[:, 1] = 1.0
    width[rows, rows + 1] -= 1.0
    width[rows, rows + 2] -= 1.0
    return _FlatMaps(
        area=sp.csr_matrix(area),
        speed=sp.csr_matrix(speed_all[1:]),
        accel=sp.csr_matrix((speed_all[1:] - speed_all[:-1]) / dt_s),
        width=sp.csr_matrix(width / (2.0 * k_c)),
    )


class TactileMpcSolver:
    """Solves the tactile MPC problem from a state; setup happens once, here."""

    def __init__(self, config: MpcConfig) -> None:
        self.config = config
        self._unit = config.area_unit_px
        self.model = ContactModel(config.k_c_px_per_mm / self._unit, config.dt_s)
        self._phi, self._gamma = self.model.prediction(config.horizon)
        self._build()

    # ---------------------------------------------------------------- construction

    def _build(self) -> None:
        cfg, horizon = self.config, self.config.horizon
        limits = cfg.limits
        k_c, dt = self.model.k_c_unit_per_mm, self.model.dt_s
        maps = _flat_maps(horizon, k_c, dt)
        factor = np.ones(horizon)
        factor[-1] = cfg.terminal_weight
        w_area = cfg.q_c * self._unit**2 * factor
        w_speed = cfg.q_v * factor

        # The area sequence c_0 .. c_{N+1} is linear in z = [c_0, p_0, v_0, c_desired] and the
        # decisions y: c_0 and c_1 = c_0 - K_c dt v_0 are known, and y_j = c_{j+1} - free_{j+1}
        # is the deviation from the free (a = 0) response c_k = c_0 - K_c dt k v_0. Measuring
        # from the free response makes each constraint row's A @ y the deviation of a, v or p
        # from its free value (no large cancelling terms), so OSQP's relative tolerance
        # bounds the box violation in physical units (about eps_rel * 30 mm/s^2 on a).
        steps = np.arange(horizon + 2, dtype=float)
        free = np.column_stack(
            [np.ones(horizon + 2), np.zeros(horizon + 2), -k_c * dt * steps, np.zeros(horizon + 2)]
        )

        def split(matrix: sp.csr_matrix) -> tuple[np.ndarray, sp.csc_matrix]:
            """(the matrix's action on z, its action on the decisions y)."""
            return np.asarray(matrix @ free), sp.csc_matrix(matrix[:, 2:])

        area_z, area_y = split(maps.area)
        speed_z, speed_y = split(maps.speed)
        accel_z, accel_y = split(maps.accel)
        width_z, width_y = split(maps.width)
        width_z = width_z + np.array([0.0, 1.0, 0.0, 0.0])  # p_k = p_0 + (...)
        target_z = np.zeros((horizon, 4))
        target_z[:, 3] = 1.0
        area_err_z = area_z - target_z

        hessian = 2.0 * (
            area_y.T @ sp.diags(w_area) @ area_y
            + speed_y.T @ sp.diags(w_speed) @ speed_y
            + cfg.q_a * (accel_y.T @ accel_y)
        )
        self._q_of_z = 2.0 * (
            area_y.T @ (w_area[:, None] * area_err_z)
            + speed_y.T @ (w_speed[:, None] * speed_z)
            + cfg.q_a * (accel_y.T @ accel_z)
        )
        constraints = sp.vstack([accel_y, speed_y, width_y]).tocsc()
        # Dense copies for the optimality check (N = 30: small products beat sparse overhead).
        self._constraints_t = constraints.T.toarray()
        self._hessian = hessian.toarray()
        # The whole cost at y = 0 (the free response) is a quadratic form in z: r(z) = z' R z.
        self._cost_of_z = (
            area_err_z.T @ (w_area[:, None] * area_err_z)
            + speed_z.T @ (w_speed[:, None] * speed_z)
            + cfg.q_a * (accel_z.T @ accel_z)
        )
        self._bound_of_z = np.vstack([accel_z, speed_z, width_z])
        self._free = free
        ones = np.ones(horizon)
        self._low = np.concatenate(
            [-limits.accel_max_mm_s2 * ones, -limits.speed_max_mm_s * ones, limits.width_min_mm * ones]
        )
        self._high = np.concatenate(
            [limits.accel_max_mm_s2 * ones, limits.speed_max_mm_s * ones, limits.width_max_mm * ones]
        )

        # Closed form: y* = -H^-1 q(z); every output is then linear in z.
        dense_hessian = hessian.toarray()
        cho = scipy.linalg.cho_factor(dense_hessian)
        self._hessian_inv = scipy.linalg.cho_solve(cho, np.eye(horizon))
        y_of_z = -scipy.linalg.cho_solve(cho, self._q_of_z)
        outputs_y = sp.vstack([accel_y, area_y, width_y, speed_y])
        outputs_z = np.vstack([accel_z, area_z, width_z, speed_z])
        self._outputs_y = outputs_y.tocsr()
        self._outputs_z = outputs_z
        self._gain = outputs_z + outputs_y @ y_of_z  # [a; c; p; v] = gain @ z
        constrained = slice(0, horizon), slice(3 * horizon, 4 * horizon), slice(2 * horizon, 3 * horizon)
        self._gain_bounded = np.vstack([self._gain[s] for s in constrained])

        settings = cfg.solver
        z0 = np.array(
            [
                cfg.c_desired_px / self._unit,
                0.5 * (limits.width_min_mm + limits.width_max_mm),
                0.0,
                cfg.c_desired_px / self._unit,
            ]
        )
        offset = self._bound_of_z @ z0
        self._qp = osqp.OSQP()
        self._qp.setup(
            sp.triu(hessian).tocsc(),
            self._q_of_z @ z0,
            constraints,
            self._low - offset,
            self._high - offset,
            verbose=False,
            max_iter=settings.max_iter,
            eps_abs=settings.eps_abs,
            eps_rel=settings.eps_rel,
            check_termination=settings.check_termination,
            polishing=settings.polishing,
            warm_starting=settings.warm_starting,
        )
        self._eps = (settings.eps_abs, settings.eps_rel)
        self._polish = settings.polishing
        self._condensed = CondensedMpcSolver(
            cfg, max_iter=settings.condensed_max_iter, eps_abs=settings.eps_abs, eps_rel=settings.eps_rel
        )
        self.gap_retries = 0  # solves re-run with tighter tolerances after a failed gap check

    # ---------------------------------------------------------------- solving

    def _z(
        self, contact_area_px: float, width_mm: float, speed_mm_s: float, c_desired_px: float | None
    ) -> np.ndarray:
        target = self.config.c_desired_px if c_desired_px is None else c_desired_px
        return np.array([contact_area_px / self._unit, width_mm, speed_mm_s, target / self._unit])

    def solve(
        self, contact_area_px: float, width_mm: float, speed_mm_s: float, c_desired_px: float | None = None
    ) -> MpcPlan:
        """The constrained optimum from state ``(c, p, v)``: closed form when no limit binds."""
        z = self._z(contact_area_px, width_mm, speed_mm_s, c_desired_px)
        bounded = self._gain_bounded @ z
        if np.all(bounded >= self._low - _FEASIBLE_SLACK) and np.all(bounded <= self._high + _FEASIBLE_SLACK):
            return self._plan(self._gain @ z, "closed_form", "unconstrained optimum", 0)
        return self._solve_qp(z)

    def solve_qp(
        self, contact_area_px: float, width_mm: float, speed_mm_s: float, c_desired_px: float | None = None
    ) -> MpcPlan:
        """The same problem, always through OSQP (to check the closed form against)."""
        return self._solve_qp(self._z(contact_area_px, width_mm, speed_mm_s, c_desired_px))

    def optimality_gap(self, z: np.ndarray, x: np.ndarray, dual: np.ndarray) -> tuple[float, float]:
        """``(cost of the flat decisions x, dual lower bound from multipliers dual)``, both
        whole MPC costs from the scaled state ``z`` (see the module docstring)."""
        q = self._q_of_z @ z
        offset = self._bound_of_z @ z
        low, high = self._low - offset, self._high - offset
        constant = float(z @ self._cost_of_z @ z)
        cost = float(0.5 * x @ (self._hessian @ x) + q @ x) + constant
        w = q + self._constraints_t @ dual
        bound = (-0.5 * float(w @ (self._hessian_inv @ w))
                 - float(high @ np.maximum(dual, 0.0)) - float(low @ np.minimum(dual, 0.0))
                 + constant)
        return cost, bound

    def _certified(self, z: np.ndarray, x: np.ndarray, dual: np.ndarray) -> bool:
        cost, bound = self.optimality_gap(z, x, dual)
        return bool(np.isfinite(cost) and np.isfinite(bound)
                    and cost - bound <= OPTIMALITY_GAP * max(bound, 0.0) + 1e-12)

    def _flat_of_plan(self, z: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The flat decisions (areas c_2 .. c_{N+1} from the free response) of a plan."""
        k_c, dt = self.model.k_c_unit_per_mm, self.model.dt_s
        areas = states[:, 0] / self._unit  # c_1 .. c_N
        last = areas[-1] - k_c * dt * states[-1, 2]  # c_{N+1}
        c = np.concatenate([areas[1:], [last]])
        return np.asarray(c - (self._free[2:] @ z))

    def _solve_flat(self, z: np.ndarray) -> tuple[Any, int]:
        """OSQP on the flat form: ``(result, iterations)``; a SOLVED result that fails the
        optimality check is solved again with tighter tolerances, and None is returned if it
        still fails."""
        offset = self._bound_of_z @ z
        self._qp.update(q=self._q_of_z @ z, l=self._low - offset, u=self._high - offset)
        result = self._qp.solve(raise_error=False)
        iterations = int(result.info.iter)
        if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED or self._certified(z, result.x, result.y):
            return result, iterations
        # Not certified: first OSQP's polish (a direct solve on the guessed active set, from
        # the warm start: a few tens of microseconds), then tighter tolerances.
        self.gap_retries += 1
        for settings, restore in (({"polishing": True}, {"polishing": self._polish}),
                                  ({"eps_abs": GAP_RETRY_EPS, "eps_rel": GAP_RETRY_EPS},
                                   {"eps_abs": self._eps[0], "eps_rel": self._eps[1]})):
            self._qp.update_settings(**settings)
            try:
                with _osqp_polish_quiet() if "polishing" in settings else contextlib.nullcontext():
                    result = self._qp.solve(raise_error=False)
            finally:
                self._qp.update_settings(**restore)
            iterations += int(result.info.iter)
            if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
                return result, iterations
            if self._certified(z, result.x, result.y):
                return result, iterations
        return None, iterations

    def _solve_qp(self, z: np.ndarray) -> MpcPlan:
        horizon = self.config.horizon
        result, iterations = self._solve_flat(z)
        if result is None:
            return self._solve_condensed(z, iterations, "flat plan failed the optimality check")
        info = result.info
        # A failed solve leaves finite garbage in x; only a SOLVED status makes it a plan.
        if info.status_val != osqp.SolverStatus.OSQP_SOLVED or not np.all(np.isfinite(result.x)):
            log.debug("OSQP failed: %s after %d iterations", info.status, info.iter)
            if info.status_val in _INFEASIBLE:
                return failed_plan(horizon, str(info.status), iterations)
            # Not converged: long saturated stretches slow ADMM down on the difference rows;
            # the condensed form (identity rows on a) converges there.
            return self._solve_condensed(z, iterations, str(info.status))
        outputs = self._outputs_z @ z + self._outputs_y @ result.x
        limit = self.config.limits.accel_max_mm_s2
        accel = outputs[:horizon]
        if np.max(np.abs(accel)) > limit * (1.0 + 1e-2) + 1e-3:
            log.debug("OSQP solution leaves the acceleration box: %g", np.max(np.abs(accel)))
            return failed_plan(horizon, "solution outside the box", iterations)
        # Clip the solver's tolerance-sized excursions so the plan honours the box exactly.
        outputs[:horizon] = np.clip(accel, -limit, limit)
        return self._plan(outputs, "osqp", str(info.status), iterations)

    def _solve_condensed(self, z: np.ndarray, iterations: int, why: str) -> MpcPlan:
        horizon = self.config.horizon
        condensed = self._condensed
        second = condensed.solve(z[0] * self._unit, z[1], z[2], z[3] * self._unit)
        iterations += second.iterations

        def certified(plan: MpcPlan) -> bool:
            dual = condensed.last_dual
            return dual is not None and self._certified(z, self._flat_of_plan(z, plan.states), dual)

        if second.ok and not certified(second):
            self.gap_retries += 1
            condensed.tighten(GAP_RETRY_EPS)
            try:
                second = condensed.solve(z[0] * self._unit, z[1], z[2], z[3] * self._unit)
            finally:
                condensed.tighten(None)
            iterations += second.iterations
            if second.ok and not certified(second):
                return failed_plan(horizon, f"{why}; condensed plan failed the optimality check",
                                   iterations)
        if not second.ok:
            return failed_plan(horizon, second.status, iterations)
        return MpcPlan(
            second.accel_mm_s2, second.states, True, "osqp_condensed", second.status, iterations
        )

    def _plan(self, outputs: np.ndarray, path: str, status: str, iterations: int) -> MpcPlan:
        horizon = self.config.horizon
        states = outputs[horizon:].reshape(STATE_DIM, horizon).T.copy()
        states[:, 0] *= self._unit
        return MpcPlan(outputs[:horizon].copy(), states, True, path, status, iterations)

    def predict(
        self, contact_area_px: float, width_mm: float, speed_mm_s: float, accel_mm_s2: np.ndarray
    ) -> np.ndarray:
        """Predicted ``[c_px, p_mm, v_mm_s]`` for steps 1..N under a given plan (eq. 1)."""
        s0 = np.array([contact_area_px / self._unit, width_mm, speed_mm_s])
        states = (self._phi @ s0 + self._gamma @ accel_mm_s2).reshape(-1, STATE_DIM)
        states[:, 0] *= self._unit
        return states
