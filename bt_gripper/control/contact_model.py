"""The paper's grasp model (eq. 1) and its stacked N-step prediction.

State ``s = [c, p, v]``: contact area ``c`` in ``area_unit_px`` (kilo-pixels by default, so the
QP is well conditioned), gripper width ``p`` in mm and its rate ``v`` in mm/s (positive =
opening). Input: acceleration ``a`` in mm/s^2. One step of ``dt_s``::

    c+ = c - K_c dt v        p+ = p + dt v + dt^2/2 a        v+ = v + dt a

Closing the gripper (v < 0) grows the contact area. Index constants ``C``, ``P``, ``V`` name the
state components.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

C, P, V = 0, 1, 2
STATE_DIM = 3


@dataclass(frozen=True)
class ContactModel:
    """Discrete linear model of contact area and gripper motion."""

    k_c_unit_per_mm: float
    dt_s: float

    @property
    def a_matrix(self) -> np.ndarray:
        dt = self.dt_s
        return np.array([[1.0, 0.0, -self.k_c_unit_per_mm * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])

    @property
    def b_vector(self) -> np.ndarray:
        dt = self.dt_s
        return np.array([0.0, 0.5 * dt * dt, dt])

    def step(self, state: np.ndarray, accel_mm_s2: float) -> np.ndarray:
        """The state one step later."""
        return self.a_matrix @ state + self.b_vector * accel_mm_s2

    def prediction(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """``(phi, gamma)`` with ``S = phi @ s0 + gamma @ a``.

        ``S`` stacks the predicted states ``s_1 .. s_N`` (shape ``(3N,)``, state-major blocks
        ``[c_k, p_k, v_k]``) for the accelerations ``a_0 .. a_{N-1}``.
        """
        a_mat, b_vec = self.a_matrix, self.b_vector
        phi = np.zeros((STATE_DIM * horizon, STATE_DIM))
        gamma = np.zeros((STATE_DIM * horizon, horizon))
        powers = [np.eye(STATE_DIM)]
        for _ in range(horizon):
            powers.append(a_mat @ powers[-1])
        impulse = [power @ b_vec for power in powers]
        for k in range(1, horizon + 1):
            rows = slice(STATE_DIM * (k - 1), STATE_DIM * k)
            phi[rows] = powers[k]
            for j in range(k):
                gamma[rows, j] = impulse[k - 1 - j]
        return phi, gamma
