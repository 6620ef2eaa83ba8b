"""The arithmetic of one frame of the motion check, Eq. (H1), in one compiled call.

:class:`dmfftc.runtime.health.MotionCheck` runs at every accepted sample of the readable loop
and of the streaming runtime; with numpy its per-frame terms were a dozen small array
operations (about a third of a runtime step). Hand-written numba as every kernel of the
package; the sums run left to right, so they differ from numpy's (BLAS) order in the last
bit, which moves the statistic ``z`` by about 1e-16 of itself: a flag (``z > 5`` held for a
second) could only differ at an exact tie.
"""

from __future__ import annotations

import math

from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = ["motion_terms"]


@njit(**LEAF)
def motion_terms(J0, th, th0, r, r0, r2, t2, rel2, floor2):  # type: ignore[no-untyped-def]
    """``(‖ε‖², denominator)`` of one frame of Eq. (H1).

    ``ε = (r − r0) − Ĵ0 (θ − θ0)``; the denominator is ``2mσr² + 2σθ²‖Ĵ0‖_F²
    + c²‖Ĵ0 Δθ‖² + ε0²`` with ``r2 = σr²``, ``t2 = σθ²``, ``rel2 = c²``, ``floor2 = ε0²``.
    A numerator that is not finite (a blown-up Ĵ) is returned as ``inf``.

    Args:
        J0: the estimate held at the earlier frame (m, n) [m/rad].
        th, th0: joint angles at the two frames (n,) [rad]; r, r0: positions (m,) [m].
        r2, t2, rel2, floor2: the terms' constants (see above).
    """
    m, n = J0.shape
    num = 0.0
    jj = 0.0
    pp = 0.0
    for i in range(m):
        p = 0.0
        for j in range(n):
            c = J0[i, j]
            p += c * (th[j] - th0[j])
            jj += c * c
        e = (r[i] - r0[i]) - p
        num += e * e
        pp += p * p
    if not math.isfinite(num):
        num = math.inf
    return num, 2.0 * m * r2 + 2.0 * t2 * jj + rel2 * pp + floor2
