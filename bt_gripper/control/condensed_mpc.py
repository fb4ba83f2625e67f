"""A LeTac-MPC-style condensed formulation of the same problem: the baseline for benchmarks.

As in the public LeTac-MPC controller (``model_based_mpc.py``): the decision variables are the
N accelerations only, with the prediction ``S = T s_0 + Gamma a`` folded into a dense Hessian
``2 (R + Gamma' Q Gamma)``; the contact area stays in pixels; OSQP is set up once with
``warm_starting=True, max_iter=8000`` and otherwise default settings, and only ``q``, ``l`` and
``u`` are updated per solve. The constraints are the same boxes as
:class:`~bt_gripper.control.mpc_solver.TactileMpcSolver` (LeTac has no position rows; they are
added here so that both solve the same problem). Every solve goes through OSQP.

With the paper's Table II weights this Hessian has a condition number of about 2.7e7, which is
why OSQP's answer at its default tolerance can be far from the optimum here.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from .contact_model import STATE_DIM, ContactModel
from .mpc_config import MpcConfig
from .mpc_plan import MpcPlan, failed_plan


class CondensedMpcSolver:
    """Solves the tactile MPC problem in the condensed form, always with OSQP."""

    def __init__(
        self, config: MpcConfig, *, max_iter: int = 8000, eps_abs: float = 1e-3, eps_rel: float = 1e-3
    ) -> None:
        self.config = config
        horizon, limits = config.horizon, config.limits
        self.model = ContactModel(config.k_c_px_per_mm, config.dt_s)  # area in pixels
        phi, gamma = self.model.prediction(horizon)
        factor = np.ones(horizon)
        factor[-1] = config.terminal_weight
        weights = np.zeros((horizon, STATE_DIM))
        weights[:, 0] = config.q_c * factor
        weights[:, 2] = config.q_v * factor
        w = weights.reshape(-1)
        self._phi, self._gamma = phi, gamma
        self._qg = gamma.T * w  # Gamma' Q
        self._reference = np.tile([1.0, 0.0, 0.0], horizon)
        hessian = 2.0 * (config.q_a * np.eye(horizon) + self._qg @ gamma)
        self._rows_v = gamma[2::STATE_DIM]
        self._rows_p = gamma[1::STATE_DIM]
        self._phi_v = phi[2::STATE_DIM]
        self._phi_p = phi[1::STATE_DIM]
        constraints = np.vstack([np.eye(horizon), self._rows_v, self._rows_p])
        ones = np.ones(horizon)
        self._accel = limits.accel_max_mm_s2 * ones
        self._speed = limits.speed_max_mm_s * ones
        self._width = (limits.width_min_mm * ones, limits.width_max_mm * ones)
        s0 = np.array([config.c_desired_px, 0.5 * (limits.width_min_mm + limits.width_max_mm), 0.0])
        low, high = self._bounds(s0)
        self.last_dual: np.ndarray | None = None  # the multipliers of the last SOLVED answer
        self._eps = (eps_abs, eps_rel)
        self._qp = osqp.OSQP()
        self._qp.setup(
            sp.csc_matrix(np.triu(hessian)),
            self._q(s0, config.c_desired_px),
            sp.csc_matrix(constraints),
            low,
            high,
            verbose=False,
            warm_starting=True,
            max_iter=max_iter,
            eps_abs=eps_abs,
            eps_rel=eps_rel,
        )

    def tighten(self, eps: float | None) -> None:
        """Solves with both tolerances at ``eps`` from now on (None: back to the set-up ones)."""
        eps_abs, eps_rel = self._eps if eps is None else (eps, eps)
        self._qp.update_settings(eps_abs=eps_abs, eps_rel=eps_rel)

    def _q(self, s0: np.ndarray, c_desired_px: float) -> np.ndarray:
        return 2.0 * self._qg @ (self._phi @ s0 - c_desired_px * self._reference)

    def _bounds(self, s0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        free_v, free_p = self._phi_v @ s0, self._phi_p @ s0
        low = np.concatenate([-self._accel, -self._speed - free_v, self._width[0] - free_p])
        high = np.concatenate([self._accel, self._speed - free_v, self._width[1] - free_p])
        return low, high

    def solve(
        self, contact_area_px: float, width_mm: float, speed_mm_s: float, c_desired_px: float | None = None
    ) -> MpcPlan:
        """OSQP's answer from state ``(c, p, v)``; ``ok`` only when the status is SOLVED."""
        target = self.config.c_desired_px if c_desired_px is None else c_desired_px
        s0 = np.array([contact_area_px, width_mm, speed_mm_s])
        low, high = self._bounds(s0)
        self._qp.update(q=self._q(s0, target), l=low, u=high)
        result = self._qp.solve(raise_error=False)
        info = result.info
        horizon = self.config.horizon
        if info.status_val != osqp.SolverStatus.OSQP_SOLVED or not np.all(np.isfinite(result.x)):
            self.last_dual = None
            return failed_plan(horizon, str(info.status), int(info.iter))
        self.last_dual = np.array(result.y)
        accel = np.clip(result.x, -self._accel, self._accel)
        states = (self._phi @ s0 + self._gamma @ accel).reshape(horizon, STATE_DIM)
        return MpcPlan(accel, states, True, "osqp", str(info.status), int(info.iter))
