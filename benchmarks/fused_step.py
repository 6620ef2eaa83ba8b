"""A prototype of a one-dispatch ``DMFFTCController.step`` (exact solver), to size that change.

Not part of the package: ``benchmarks/run.py`` times it beside ``DMFFTCController.step``.
Since ``dmfftc.controller_step`` the package's step runs its kernels in one compiled call
too; this prototype also leaves out what that step keeps in Python (the input checks of
``step``, the locked-set test, the solver's and the estimator's bookkeeping), so the
difference between the two rows is that Python. It mirrors the model-free controller with a
``ZeroingEstimator`` and the non-strict exact solver (commands agree with
``DMFFTCController.step`` to rounding; checked in ``run.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dmfftc.controller import DMFFTCController, assemble_qp
from dmfftc.engine_glue import copy_array, finite_array, reset_estimator
from dmfftc.estimator.zeroing import ZeroingEstimator, zeroing_update
from dmfftc.plant.base import Measurement
from dmfftc.solver.exact import EXACT_CONVERGED, ExactSolver, exact_kernel


@njit(cache=True)
def _step(  # type: ignore[no-untyped-def]
    theta, r_e, r_d, rd_dot, speed_limit, e_theta, e_r, V, W, Jh, J_good, locked, C, d, lo, hi,
    H, u, x, work, lim_lo, lim_hi, vmax, fpar, state
):  # fmt: skip
    """Update Ĵ, solve QP2, write the command into ``x``; ``state = [k, restart, warm]``."""
    if not (finite_array(theta) and finite_array(r_e)):
        state[1] = 1
        x[:] = 0.0
        return
    est = (e_theta, e_r, V, W, Jh)
    if state[1]:
        reset_estimator(est, theta, r_e, Jh[0])
        state[0], state[1] = 0, 0
    else:
        state[0] = zeroing_update(theta, r_e, e_theta, e_r, V, W, Jh, state[0], int(fpar[4]),
                                  fpar[0], fpar[3], fpar[5], True)  # fmt: skip
    if finite_array(Jh[0]):
        copy_array(Jh[0], J_good)
    else:
        reset_estimator(est, theta, r_e, J_good)
        state[0] = 0
    assemble_qp(Jh[0], locked, r_d, rd_dot, r_e, theta, fpar[1], fpar[2], lim_lo, lim_hi,
                vmax, speed_limit, C, d, lo, hi)  # fmt: skip
    if not state[2]:
        u[:] = 0.0
    _, _, status = exact_kernel(C, d, lo, hi, u, x, 50, 1e-13, work, H)
    state[2] = 1 if status == EXACT_CONVERGED else 0
    for j in range(x.shape[0]):
        if locked[j]:
            x[j] = 0.0
    if not finite_array(x):
        x[:] = 0.0


class FusedController:
    """``DMFFTCController.step`` for ds1/ds2 + exact in one numba dispatch (prototype).

    Args:
        controller: A reset ``DMFFTCController`` (its limits, gains and estimator state are
            copied).
    """

    def __init__(self, controller: DMFFTCController) -> None:
        est, solver = controller.estimator, controller.solver
        assert isinstance(est, ZeroingEstimator) and isinstance(solver, ExactSolver)
        n, m = controller.n, controller.m
        self.controller = controller
        self.J = est.J.copy()
        self._est = (est._theta.copy(), est._r.copy(), np.zeros((3, n)), np.zeros((3, m)))
        self._Jh = np.empty((3, m, n))
        self._Jh[:] = est.J
        self._J_good = est.J.copy()
        self._lims = (controller.theta_lo, controller.theta_hi, controller.vmax)
        self._fpar = np.array(
            [controller.dt, controller.mu1, controller.beta, est.mu2, est.order, est.min_speed]
        )
        self._state = np.zeros(3, dtype=np.int64)
        self._x = np.zeros(n)
        self._work = np.empty(7 * n + 4 * (m + n))
        self._locked_key = b""
        self._set_locked(np.zeros(n, dtype=bool))

    def _set_locked(self, locked: np.ndarray) -> None:
        m, n = self.controller.m, self.controller.n
        idx = np.flatnonzero(locked)
        self._locked = locked.copy()
        self._locked_key = locked.tobytes()
        self._C = np.zeros((m + len(idx), n))
        self._C[np.arange(m, m + len(idx)), idx] = 1.0
        self._d = np.zeros(m + len(idx))
        self._H = np.empty((m + len(idx), m + len(idx)))
        self._u = np.zeros(m + len(idx))
        self._lo, self._hi = np.empty(n), np.empty(n)
        self._state[2] = 0

    def step(self, measurement: Measurement, r_d: np.ndarray, rd_dot: np.ndarray,
             locked: np.ndarray, speed_limit: np.ndarray) -> np.ndarray:  # fmt: skip
        """The command [rad/s] for this instant (the rank check on changes is left out)."""
        if locked.tobytes() != self._locked_key:
            self._set_locked(locked)
        _step(
            measurement.theta, measurement.position, r_d, rd_dot, speed_limit, *self._est,
            self._Jh, self._J_good, self._locked, self._C, self._d, self._lo, self._hi, self._H,
            self._u, self._x, self._work, *self._lims, self._fpar, self._state,
        )  # fmt: skip
        return self._x.copy()
