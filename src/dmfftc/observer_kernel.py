"""The discrete joint-state observer's step, Eqs. (61)-(66), as a numba kernel.

:class:`dmfftc.observer.JointStateObserver` (the readable observer, Sec. V) and the
compiled loop (:mod:`dmfftc.engine_detect`) both run :func:`observer_update`, one kernel
for the equations. :func:`error_system` is its linearisation at a constant command, from
which the observer predicts the noise of its estimate. Hand-written loops because the
kernel runs inside compiled loops.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from dmfftc.kernel_options import LEAF

__all__ = ["error_system", "observer_update"]

FloatArray = NDArray[np.float64]


@njit(**LEAF)  # allocates nothing: no reference counting of its arrays per call
def observer_update(  # type: ignore[no-untyped-def]
    theta,
    command,
    theta_prev,
    Y,
    S,
    E,
    excited,
    k,
    order,
    dt,
    mu3,
    k1,
    k2,
    min_command,
    sigma_lo,
    sigma_hi,
):
    """One step of the discrete observer, Eqs. (61)–(66), in place. Returns the new step count.

    Args:
        theta: measured joint angles θ_r,k [rad], (n,).
        command: joint-velocity command θ̇_cmd [rad/s] applied over the gap that ended
            with ``theta``, (n,).
        theta_prev: the previous measurement θ_r,k−1 [rad] (overwritten with ``theta``).
        Y: (3, n) history ỹ_k, ỹ_{k−1}, ỹ_{k−2} [rad] (row 0 newest; receives ỹ_{k+1}).
        S: (3, n) history of σ̂ (row 0 newest; receives the new estimate).
        E: (n,) mean-square command [rad²/s²], a first-order filter of rate μ3.
        excited: (n,) bool, set to whether σ̂_i was adapted at this step.
        k: number of steps since the last (re)start; k ≤ 2 uses Euler, Eqs. (62), (65).
        order: 1 (Euler throughout) or 2 (Taylor–Zhang for k > 2, Eqs. (63), (66)).
        dt: sampling gap φ [s]; mu3: excitation-filter rate [1/s]; k1: innovation gain
            [1/s]; k2: adaptation rate [1/s].
        min_command: excitation threshold on √E [rad/s].
        sigma_lo, sigma_hi: projection bounds of σ̂.
    """
    n = theta.shape[0]
    inv = 1.0 / dt
    k += 1
    three = order == 2 and k > 2
    gate2 = min_command * min_command
    for i in range(n):
        u = command[i]
        v = (theta[i] - theta_prev[i]) * inv  # measured θ̇_r over the gap
        theta_prev[i] = theta[i]
        E[i] += dt * mu3 * (u * u - E[i])
        s0 = S[0, i]
        # Eq. (61): ỹ̇ = −Λ̃ θ̇_cmd − k1 ỹ, with the unknown Λθ̇_cmd measured as θ̇_r
        yd = s0 * u - v - k1 * Y[0, i]
        # Eq. (63) (Taylor–Zhang), or Eq. (62) (Euler) for k <= 2
        yn = (1.5 * Y[0, i] - Y[1, i] + 0.5 * Y[2, i] + dt * yd) if three else Y[0, i] + dt * yd
        Y[2, i] = Y[1, i]
        Y[1, i] = Y[0, i]
        Y[0, i] = yn
        if u != 0.0 and E[i] >= gate2:
            excited[i] = True
            # Eq. (64), normalised: Λ̃̇ = k1 k2 θ̇_cmd ỹ / m², and σ̂̇ = −Λ̃̇ (Λ constant)
            sd = -k1 * k2 * u * yn / max(E[i], u * u)
            # Eq. (66) (Taylor–Zhang), or Eq. (65) (Euler) for k <= 2
            sn = (1.5 * s0 - S[1, i] + 0.5 * S[2, i] + dt * sd) if three else s0 + dt * sd
            if sn < sigma_lo or sn > sigma_hi:  # projection: hold at the bound
                sn = min(max(sn, sigma_lo), sigma_hi)
                S[2, i] = sn
                S[1, i] = sn
            else:
                S[2, i] = S[1, i]
                S[1, i] = s0
            S[0, i] = sn
        else:  # not excited: hold σ̂ and forget its history (the next step restarts cleanly)
            excited[i] = False
            S[2, i] = s0
            S[1, i] = s0
    return k


def error_system(order: int, dt: float, k1: float, k2: float) -> tuple[FloatArray, FloatArray]:
    """Linearised per-joint error system of :func:`observer_update` at a constant command.

    State ``[ỹ_k, ỹ_{k−1}, ỹ_{k−2}, σ̂_k, σ̂_{k−1}, σ̂_{k−2}, w_{k−1}]`` for a command of
    1 rad/s (the normalised law makes the dynamics independent of its size), input the
    joint-angle noise ``w_k`` [rad]. Returns ``(A, b)`` with ``x_{k+1} = A x_k + b w_k``.
    """

    def step(x: FloatArray, w: float) -> FloatArray:
        y0, y1, y2, s0, s1, s2, wp = x
        if order == 2:
            yn = 1.5 * y0 - y1 + 0.5 * y2 + dt * (s0 - k1 * y0) - (w - wp)
            sn = 1.5 * s0 - s1 + 0.5 * s2 - dt * k1 * k2 * yn
        else:
            yn = y0 + dt * (s0 - k1 * y0) - (w - wp)
            sn = s0 - dt * k1 * k2 * yn
        return np.array([yn, y0, y1, sn, s0, s1, w])

    eye = np.eye(7)
    A = np.column_stack([step(eye[j], 0.0) for j in range(7)])
    b = step(np.zeros(7), 1.0)
    return A, b
