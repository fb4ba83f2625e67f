"""The result of one tactile-MPC solve (shared by the formulations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact_model import STATE_DIM


@dataclass(frozen=True)
class MpcPlan:
    """One solve's result.

    Attributes:
        accel_mm_s2: planned accelerations ``a_0 .. a_{N-1}``.
        states: predicted ``[c_px, p_mm, v_mm_s]`` for steps 1..N, shape ``(N, 3)``.
        ok: False when the solver failed; then ``accel_mm_s2`` and ``states`` are zeros.
        path: ``"closed_form"``, ``"osqp"``, ``"osqp_condensed"`` or ``"failed"``.
        status: OSQP status text (``"unconstrained optimum"`` for the closed form).
        iterations: OSQP iterations, summed over the formulations tried (0: closed form).
    """

    accel_mm_s2: np.ndarray
    states: np.ndarray
    ok: bool
    path: str
    status: str
    iterations: int


def failed_plan(horizon: int, status: str, iterations: int) -> MpcPlan:
    """A plan that must not be used."""
    return MpcPlan(np.zeros(horizon), np.zeros((horizon, STATE_DIM)), False, "failed", status, iterations)
