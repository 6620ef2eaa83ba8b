"""The pseudoinverse fault-tolerant baseline (the paper's related work, Sec. II).

A :class:`~dmfftc.controller.DMFFTCController` whose QP is replaced by the damped
pseudoinverse of the free joints' Jacobian, saturated joint by joint: the textbook scheme
the paper compares against, on the same estimators, safety clamp and fault handling.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from dmfftc.controller import DMFFTCController
from dmfftc.errors import ConfigError
from dmfftc.solver.exact import ExactSolver

__all__ = ["PseudoinverseController", "pinv_kernel"]


class PseudoinverseController(DMFFTCController):
    """The classic pseudoinverse fault-tolerant scheme (the paper's related work, Sec. II).

    The locked joints' columns are removed and the (damped) pseudoinverse of the
    remaining Jacobian gives the command,
    ``θ̇_F = J_Fᵀ (J_F J_Fᵀ + λ² I)⁻¹ (ṙ_d + μ1 (r_d − r_e))``, ``θ̇_locked = 0``,
    which is then saturated to ``ξ±`` of Eq. (17) joint by joint (a pseudoinverse
    scheme has no other way to respect limits). With a model Jacobian
    (:class:`~dmfftc.estimator.model.ModelJacobian`) this is the textbook baseline.

    Args:
        damping: λ [m] of the damped least squares (0: the plain pseudoinverse).
        **kwargs: as :class:`DMFFTCController` except ``solver``.
    """

    def __init__(self, *, damping: float = 0.0, **kwargs: Any) -> None:
        if isinstance(damping, bool) or not isinstance(damping, int | float):
            raise ConfigError(f"controller.damping must be a number >= 0 [m], got {damping!r}")
        if not (math.isfinite(damping) and damping >= 0):
            raise ConfigError(f"controller.damping must be >= 0 [m], got {damping}")
        super().__init__(solver=ExactSolver(), **kwargs)
        self.damping = float(damping)
        self._residual = math.nan

    @property
    def residual(self) -> float:
        """‖Ĵθ̇ − d‖ after saturation [m/s] (no QP: the task-space residual)."""
        return self._residual

    def _solve(self) -> np.ndarray:
        x = np.zeros(self.n)
        self._residual = pinv_kernel(
            self._C, self._d, self._lo, self._hi, self._locked, self.damping, self.m, x
        )
        return x


# numba, so that the fast engine's loop calls the class's own arithmetic (np.linalg as
# numba implements it: LAPACK's LU solve and SVD, as numpy's).
@njit(cache=True)
def pinv_kernel(C, d, lo, hi, locked, damping, m, x):  # type: ignore[no-untyped-def]
    """The damped pseudoinverse command into ``x`` (n,), saturated to ``[lo, hi]``.

    ``θ̇_F = J_Fᵀ (J_F J_Fᵀ + λ² I)⁻¹ d_J`` with ``J = C[:m]``, ``d_J = d[:m]`` (the task
    rows of QP2's Eq. (18): ``d_J = ṙ_d + μ1 (r_d − r_e)`` [m/s]) and ``F`` the joints not
    ``locked``; the plain pseudoinverse ``J_F⁺ d_J`` (SVD) if that matrix is singular;
    ``θ̇_locked = 0``; then clipped to ``ξ±`` of Eq. (17) joint by joint [rad/s].

    Args:
        C, d: QP2's constraint rows and right-hand side (the task's ``m`` rows first).
        lo, hi: the bounds ``ξ−``, ``ξ+`` (n,) [rad/s].
        locked: the locked joints (n,) (bool).
        damping: ``λ`` [m] (0: the plain pseudoinverse).
        m: task dimension.
        x: receives the command (n,) [rad/s].

    Returns:
        ``‖J x − d_J‖`` after saturation [m/s].
    """
    n = x.shape[0]
    nf = 0
    for j in range(n):
        if not locked[j]:
            nf += 1
    J = C[:m]
    dJ = d[:m].copy()
    Jf = np.empty((m, nf))
    c = 0
    for j in range(n):
        if not locked[j]:
            Jf[:, c] = J[:, j]
            c += 1
    H = Jf @ Jf.T + damping**2 * np.eye(m)
    try:
        xf = Jf.T @ np.linalg.solve(H, dJ)
    except Exception:  # np.linalg.LinAlgError: H is singular
        xf = np.linalg.pinv(Jf) @ dJ
    for j in range(n):
        x[j] = 0.0
    c = 0
    for j in range(n):
        if not locked[j]:
            x[j] = xf[c]
            c += 1
    for j in range(n):  # np.clip (a NaN stays NaN: the controller counts the failure)
        if x[j] < lo[j]:
            x[j] = lo[j]
        elif x[j] > hi[j]:
            x[j] = hi[j]
    r = J @ x - dJ
    return np.linalg.norm(r)
