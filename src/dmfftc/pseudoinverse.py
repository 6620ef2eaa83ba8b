"""The pseudoinverse fault-tolerant baseline (the paper's related work, Sec. II).

A :class:`~dmfftc.controller.DMFFTCController` whose QP is replaced by the damped
pseudoinverse of the free joints' Jacobian, saturated joint by joint: the textbook scheme
the paper compares against, on the same estimators, safety clamp and fault handling.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dmfftc.controller import DMFFTCController
from dmfftc.errors import ConfigError
from dmfftc.solver.exact import ExactSolver

__all__ = ["PseudoinverseController"]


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
        m = self.m
        J = self._C[:m]
        d = self._d[:m]
        free = ~self._locked
        Jf = J[:, free]
        H = Jf @ Jf.T + self.damping**2 * np.eye(m)
        x = np.zeros(self.n)
        try:
            x[free] = Jf.T @ np.linalg.solve(H, d)
        except np.linalg.LinAlgError:
            x[free] = np.linalg.pinv(Jf) @ d
        np.clip(x, self._lo, self._hi, out=x)
        self._residual = float(np.linalg.norm(J @ x - d))
        return x
