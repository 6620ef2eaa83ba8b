"""The numba kernels of the built-in objectives and of the substitution ``θ̇ = p + S y``.

Both loops run these: the readable one through the objectives' classes
(:mod:`dmfftc.objective.builtin`, :func:`dmfftc.objective.base.solve_with_objective`) and
the fast engine inside its compiled loop, so the two give the same bits. Hand-written on
purpose: they run inside the compiled control loop, where numpy's BLAS (whose summation
order for ``C p`` depends on the CPU) cannot be called.

Each preference kernel fills ``p`` [rad/s] and ``s`` [rad/s] (the preferred velocity and
the diagonal scale of ``min ½‖S⁻¹(θ̇ − p)‖²``) from the measured joint angles ``theta``
[rad], the joint limits ``lower``, ``upper`` [rad] and the datasheet speed limits ``vmax``
[rad/s] (a non-finite limit counts as 1 rad/s).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = [
    "OBJ_EXCITE",
    "OBJ_LIMIT_AWARE",
    "OBJ_MID_RANGE",
    "OBJ_NONE",
    "OBJ_SMOOTH",
    "OBJ_SPEED_MARGIN",
    "objective_command",
    "objective_preference",
    "objective_problem",
]

#: Codes of the built-in objectives in :func:`objective_preference` (``OBJ_NONE``: min-norm).
OBJ_NONE, OBJ_MID_RANGE, OBJ_SPEED_MARGIN, OBJ_LIMIT_AWARE, OBJ_SMOOTH, OBJ_EXCITE = range(6)
_TWO_PI = 2 * math.pi  # as Python rounds ``2 * np.pi``


@njit(**LEAF)
def _speed(v: float) -> float:
    return v if math.isfinite(v) else 1.0


@njit(**LEAF)
def _mid_range(theta, lower, upper, vmax, gain, p):  # type: ignore[no-untyped-def]
    """``p_i = −κ θ̇⁺_i (θ_i − θ_mid,i) / h_i`` (0 on a joint without two finite limits)."""
    for i in range(theta.shape[0]):
        mid, half = 0.0, math.inf
        if math.isfinite(lower[i]) and math.isfinite(upper[i]):
            mid, half = 0.5 * (lower[i] + upper[i]), 0.5 * (upper[i] - lower[i])
        p[i] = -gain * _speed(vmax[i]) * (theta[i] - mid) / half


@njit(**LEAF)
def objective_preference(  # type: ignore[no-untyped-def]
    kind, theta, lower, upper, vmax, k, dt, last, par, freqs, p, s
):
    """``(p, S)`` of objective ``kind`` at control instant ``k`` (time ``k φ``), in place.

    Args:
        kind: one of the ``OBJ_*`` codes.
        theta, lower, upper, vmax: (n,) as in the module docstring.
        k: control instants served so far [-]; dt: φ [s].
        last: (n,) the previous command [rad/s] (``smooth``).
        par: ``[gain, margin [rad], memory, amplitude]`` of mid-range and limit-aware,
            limit-aware, smooth and excite.
        freqs: the excitation frequencies [Hz] (joint i takes ``freqs[i % len]``).
        p, s: (n,) out.
    """
    n = theta.shape[0]
    for i in range(n):
        p[i] = 0.0
        s[i] = 1.0
    if kind == OBJ_MID_RANGE:  # MidRange
        _mid_range(theta, lower, upper, vmax, par[0], p)
    elif kind == OBJ_SPEED_MARGIN:  # SpeedMargin: S = θ̇⁺
        for i in range(n):
            s[i] = _speed(vmax[i])
    elif kind == OBJ_LIMIT_AWARE:  # LimitAware: S = θ̇⁺ clip(δ/δ0, 0.05, 1), the mid-range p
        _mid_range(theta, lower, upper, vmax, par[0], p)
        for i in range(n):
            dist = min(theta[i] - lower[i], upper[i] - theta[i])
            s[i] = _speed(vmax[i]) * min(max(dist / par[1], 0.05), 1.0)
    elif kind == OBJ_SMOOTH:  # Smooth: p = α θ̇_{k−1}
        for i in range(n):
            p[i] = par[2] * last[i]
    elif kind == OBJ_EXCITE:  # Excite: p = a θ̇⁺ sin(2π f_i t)
        for i in range(n):
            f = freqs[i % freqs.shape[0]]
            p[i] = par[3] * _speed(vmax[i]) * math.sin(_TWO_PI * f * float(k) * dt)


@njit(**LEAF)
def objective_problem(C, d, lo, hi, p, s, locked, Cs, ds, los, his):  # type: ignore[no-untyped-def]
    """The paper's QP in ``y`` for ``θ̇ = p + S y`` (:mod:`dmfftc.objective.base`), in place.

    ``p`` is first clipped into ``[ξ⁻, ξ⁺]`` and set to 0 on locked joints (so ``y = 0`` is
    within the bounds); then ``Cs = C S``, ``ds = d − C p`` (summed in index order),
    ``los = (ξ⁻ − p)/S``, ``his = (ξ⁺ − p)/S``.

    Args:
        C: (q, n); d: (q,); lo, hi: (n,) the bounds ξ± [rad/s]; p, s: (n,) (``p`` updated);
        locked: (n,) bool; Cs, ds, los, his: out, shaped as C, d, lo, hi.
    """
    q, n = C.shape
    for i in range(n):
        p[i] = min(max(p[i], lo[i]), hi[i])
        if locked[i]:
            p[i] = 0.0
        los[i] = (lo[i] - p[i]) / s[i]
        his[i] = (hi[i] - p[i]) / s[i]
    for j in range(q):
        acc = 0.0
        for i in range(n):
            Cs[j, i] = C[j, i] * s[i]
            acc += C[j, i] * p[i]
        ds[j] = d[j] - acc


@njit(**LEAF)
def objective_command(p, s, y, x):  # type: ignore[no-untyped-def]
    """``x = p + S y`` [rad/s] (``x`` may be ``y`` itself)."""
    for i in range(p.shape[0]):
        x[i] = p[i] + s[i] * y[i]


def preference_arrays(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Fresh ``(p, s)`` outputs for :func:`objective_preference` (n,) each."""
    return np.zeros(n), np.ones(n)
