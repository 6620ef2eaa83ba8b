"""Recursive least squares with exponential forgetting, bounded, on DS-I's data pair.

Cost. At step k the estimate minimises, row by row (``J_i`` the i-th row of J),

.. math:: \\sum_{l \\le k} \\lambda^{k-l} (\\Delta r_{i,l} - \\Delta\\theta_l^T J_i)^2
          + \\lambda^k (J_i - J_{0,i})^T P_0^{-1} (J_i - J_{0,i}),

with the pair ``(Δθ_l, Δr_l)`` of :mod:`dmfftc.estimator.broyden` and a
forgetting factor λ ∈ [0.5, 1]. Data of age t weighs ``λ^{t/φ}``, a memory (time
constant) of ``φ/(1 − λ)``: 0.2 s for λ = 0.995 at φ = 1 ms.

Block structure. The regressor ``Δθ`` is the same for every row, so one n×n
matrix ``P = (Σ λ^{k−l} Δθ_l Δθ_lᵀ + λ^k P_0^{-1})^{-1}`` [1/rad²] serves all m
rows (see :mod:`dmfftc.estimator.kalman` for the argument), and a step costs
O(n³) for the bounded forgetting below plus O(n² + mn):

.. math:: S = \\lambda + h^T P h, \\qquad
          J_i \\mathrel{+}= P h\\, (\\Delta r_i - h^T J_i)/S, \\qquad
          P' = P - P h\\, h^T P / S, \\qquad h = \\Delta\\theta_k .

Forgetting, bounded. Plain forgetting, ``P = P'/λ``, multiplies ``P`` by 1/λ
per step in every direction the motion does not excite (a locked joint, the
directions orthogonal to a slowly turning path): it winds up exponentially.
Here the forgetting is

.. math:: P = P' + (1/\\lambda - 1)\\,(P' - P'^2 / p_{\\max}),

which acts on each eigenvalue p of the symmetric ``P'`` as
``p ↦ p (1 + (1/λ − 1)(1 − p/p_max))``: plain forgetting ``p/λ`` for
``p ≪ p_max`` (the excited directions, where ``p ≈ (1 − λ)/‖Δθ‖²``), and a
logistic approach to ``p_max`` in the directions without data, never beyond it
for λ ≥ 0.5 and ``p0 ≤ p_max``. So ``trace(P) ≤ n·p_max`` always. (A plain
trace cap that rescales ``P`` would, once the unexcited directions fill it,
cancel the forgetting in the excited ones too, and the gain along the motion
would decay as in RLS without forgetting.) ``n·p_max`` is still applied as a
numerical backstop on the trace.

θ̇ → 0. When ``‖Δθ‖/φ < min_speed`` [rad/s] nothing happens: no data, and no
forgetting either (at rest the old data is still valid, ``J`` depends on θ
only), so ``J`` and ``P`` stay exactly as they were. A non-finite sample is
ignored altogether.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError
from dmfftc.estimator.broyden import SecantEstimator, as_number, secant_pair
from dmfftc.estimator.kalman import block_measurement_update, cap_trace

__all__ = ["RLSEstimator", "rls_update"]


# Hand-written on purpose (issue 12): this update runs inside compiled (numba) loops (the
# fast engine, once per control step), where scipy or filterpy cannot be called.
@njit(cache=True)
def rls_update(
    theta: np.ndarray,
    r: np.ndarray,
    prev_theta: np.ndarray,
    prev_r: np.ndarray,
    dtheta: np.ndarray,
    dr: np.ndarray,
    Ph: np.ndarray,
    P2: np.ndarray,
    J: np.ndarray,
    P: np.ndarray,
    lam: float,
    p_max: float,
    min_step: float,
) -> int:
    """One RLS step with bounded exponential forgetting, in place, no allocation.

    Args:
        theta, r: new measurement (n,) [rad], (m,) [m].
        prev_theta, prev_r: previous measurement (updated in place).
        dtheta, dr, Ph: scratch (n,), (m,), (n,); P2: scratch (n, n).
        J: estimate (m, n) [m/rad]; P: shared matrix (n, n) [1/rad²].
        lam: forgetting factor λ ∈ [0.5, 1].
        p_max: bound on each eigenvalue of ``P`` [1/rad²].
        min_step: dead band ``min_speed · φ`` [rad] on ‖Δθ‖.

    Returns:
        1 after an update, 0 in the dead band, -1 for a non-finite sample.
    """
    ss = secant_pair(theta, r, prev_theta, prev_r, dtheta, dr)
    if ss < 0.0:
        return -1
    if ss == 0.0 or ss < min_step * min_step:
        return 0
    n = P.shape[0]
    S = block_measurement_update(J, P, dtheta, dr, Ph, lam)
    if lam < 1.0 and S > 0.0 and math.isfinite(S):
        # P2 = P'² (upper triangle), then P = P' + a (P' − P'²/p_max)
        for a in range(n):
            for b in range(a, n):
                s = 0.0
                for c in range(n):
                    s += P[a, c] * P[c, b]
                P2[a, b] = s
        f = 1.0 / lam - 1.0
        w = 1.0 / p_max
        for a in range(n):
            for b in range(a, n):
                v = P[a, b] + f * (P[a, b] - P2[a, b] * w)
                P[a, b] = v
                P[b, a] = v
    cap_trace(P, n * p_max)
    return 1


class RLSEstimator(SecantEstimator):
    """Recursive least squares with bounded forgetting, one shared n×n ``P``.

    Args:
        dt: sampling gap φ [s].
        forgetting: λ ∈ [0.5, 1] (1: no forgetting); memory φ/(1 − λ). Default
            0.98: a memory of 50 ms at φ = 1 ms, long against the gap (the noise of
            some 50 pairs averages out) and short against the seconds over which the
            Jacobian changes along the paper's paths. Along a fixed motion direction
            the gain settles at 1 − λ per step. At another φ keep the memory:
            λ = 1 − φ/τ. (docs/estimators.md: on paper-B 0.98 beats 0.99 and 0.995
            without noise and with 1 µm position noise; 0.995 is 15 % better with
            10 µm.)
        p0: initial value of ``P = p0 I`` [1/rad²]: ``J0`` counts as much as
            1/p0 rad² of motion. Default 1e6 (as much as 100 pairs with
            ‖Δθ‖ = 1e-4 rad, i.e. 0.1 s at 0.1 rad/s and φ = 1 ms).
        p_max: bound on each eigenvalue of ``P`` [1/rad²], >= p0. Default 1e8: the
            first pair in a direction without data, moved at ``‖Δθ‖ = 1e-4`` rad,
            then gets a gain of at most 1/2.
        min_speed: dead band on ``‖Δθ‖/φ`` [rad/s].

    Raises:
        ConfigError: an option is out of range.
    """

    name: ClassVar[str] = "rls"

    def __init__(
        self,
        dt: float,
        forgetting: float = 0.98,
        p0: float = 1e6,
        p_max: float = 1e8,
        min_speed: float = 1e-5,
    ) -> None:
        super().__init__(dt, min_speed)
        lam = as_number(forgetting, "estimator.forgetting")
        if not (math.isfinite(lam) and 0.5 <= lam <= 1.0):
            raise ConfigError(
                f"estimator.forgetting must be in [0.5, 1] (a memory "
                f"dt/(1 - forgetting) of at least 2 samples), got {forgetting}"
            )
        self.forgetting = lam
        self.p0 = self._positive(p0, "p0")
        self.p_max = self._positive(p_max, "p_max")
        if self.p0 > self.p_max:
            raise ConfigError(
                f"estimator.p0 ({self.p0:g}) must be <= estimator.p_max ({self.p_max:g}) [1/rad²]"
            )
        self._P = np.zeros((0, 0))
        self._P2 = np.zeros((0, 0))
        self._Ph = np.zeros(0)

    @staticmethod
    def _positive(value: float, field: str) -> float:
        v = as_number(value, f"estimator.{field}")
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(
                f"estimator.{field} must be a finite number > 0 [1/rad²], got {value}"
            )
        return v

    @property
    def memory(self) -> float:
        """The forgetting time constant φ/(1 − λ) [s] (inf for λ = 1)."""
        return math.inf if self.forgetting == 1.0 else self.dt / (1.0 - self.forgetting)

    @property
    def P(self) -> np.ndarray:
        """The shared inverse information matrix of each row of ``J`` (n×n) [1/rad²]."""
        return self._P

    def _allocate(self, m: int, n: int) -> None:
        self._P = self.p0 * np.eye(n)
        self._P2 = np.zeros((n, n))
        self._Ph = np.zeros(n)

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        self._check(theta, r_e)
        rls_update(
            theta,
            r_e,
            self._theta,
            self._r,
            self._dtheta,
            self._dr,
            self._Ph,
            self._P2,
            self._J,
            self._P,
            self.forgetting,
            self.p_max,
            self._min_step,
        )
        return self._J
