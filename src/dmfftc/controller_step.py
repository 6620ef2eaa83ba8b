"""``DMFFTCController.step_checked`` in one compiled call, for DS-I/DS-II and the exact solver.

:meth:`dmfftc.controller.DMFFTCController.step_checked` calls five compiled kernels from
Python per control instant (the estimate's update, the finite checks, the QP's assembly, the
solver's entry, the safety clamp), about 10 µs of glue on a 2 µs computation. For the
commonest configuration, a :class:`~dmfftc.estimator.zeroing.ZeroingEstimator` with the
non-strict :class:`~dmfftc.solver.exact.ExactSolver`, the min-norm objective and no position
model, :func:`compiled_step` runs the same kernels in the same order in one call, on the
estimator's and the solver's own arrays: the command, the estimate and every counter are the
same bits as the step in Python (``tests/test_controller_step.py``). What needs Python stays
there: a change of the locked set (its rank check, Eq. (7)'s rows) runs the Python step, and
a malformed QP raises through :meth:`~dmfftc.solver.exact.ExactSolver.record`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from dmfftc.controller import assemble_qp
from dmfftc.engine_glue import copy2, finite1, finite2, reset_estimator
from dmfftc.estimator.zeroing import ZeroingEstimator, zeroing_update
from dmfftc.kernel_options import LEAF
from dmfftc.runtime.guard import is_vector
from dmfftc.runtime.safety import clamp_kernel
from dmfftc.solver.base import PROBLEM_OK, check_problem_kernel
from dmfftc.solver.exact import EXACT_NONFINITE, ExactSolver
from dmfftc.solver.exact_kernel import exact_kernel

if TYPE_CHECKING:
    from dmfftc.controller import DMFFTCController
    from dmfftc.plant.base import Measurement

__all__ = ["compiled_step", "runs_compiled", "step_compiled"]

#: What :func:`compiled_step` ends with: a command in ``x``, a rejected measurement (the
#: command is 0), a malformed QP (its problem code) or a non-finite solution (command 0).
DONE, REJECTED, BAD_PROBLEM, NONFINITE_X = 0, 1, 2, 3


@njit(**LEAF)
def compiled_step(  # type: ignore[no-untyped-def]
    theta, r_e, r_d, rd_dot, speed_limit, locked, est, est_k, order, dt, mu2, min_speed,
    feedforward, restart, J_good, mu1, beta, theta_lo, theta_hi, vmax, qp, solver, tol,
    max_iterations
):  # fmt: skip
    """One step of ``DMFFTCController.step_checked`` (DS-I/DS-II, exact solver), in place.

    Args:
        theta, r_e: the measurement [rad], [m]; r_d, rd_dot: the target [m], [m/s];
            speed_limit: the known limits [rad/s]; locked: the controller's locked mask.
        est: the estimator's ``(θ, r, V, W, Jh)``; est_k: its update count; order, dt
            [s], mu2 [1/s], min_speed [rad/s], feedforward: its settings.
        restart: restart the estimator's differences first (a rejected sample before).
        J_good: the last finite estimate (m, n), updated.
        mu1, beta [1/s]; theta_lo, theta_hi [rad], vmax [rad/s]: the controller's.
        qp: ``(C, d, lo, hi)`` of the controller (Eq. (7)'s rows in place in ``C``).
        solver: ``(u, x, work, H)``: the warm start and workspace, and the command out.
        tol, max_iterations: the solver's.

    Returns:
        ``(outcome, est_k, failed, problem, k, residual, status)``: :data:`DONE` (the
        command in ``x``), :data:`REJECTED`, :data:`BAD_PROBLEM` or :data:`NONFINITE_X`; the
        estimator's count; 1 if the estimate was not finite (reset to ``J_good``); the
        problem code; the solver's steps, residual and status.
    """
    Jh = est[4]
    C, d, lo, hi = qp
    u, x, work, H = solver
    if not (finite1(theta) and finite1(r_e)):  # rejected: command 0, restart next time
        return REJECTED, est_k, 0, PROBLEM_OK, 0, math.nan, EXACT_NONFINITE
    if restart:  # ZeroingEstimator.restart_differences: Ĵ kept, the differences from here
        reset_estimator(est, theta, r_e, Jh[0])
        est_k = 0
    else:  # ZeroingEstimator.update
        est_k = zeroing_update(theta, r_e, *est, est_k, order, dt, mu2, min_speed, feedforward)
    failed = 0
    J = Jh[0]
    if finite2(J):
        copy2(J, J_good)
    else:  # ZeroingEstimator.reset(J_good, θ, r_e): back to the last finite estimate
        failed = 1
        reset_estimator(est, theta, r_e, J_good)
        est_k = 0
    assemble_qp(J, locked, r_d, rd_dot, r_e, theta, mu1, beta, theta_lo, theta_hi, vmax,
                speed_limit, C, d, lo, hi)  # fmt: skip
    problem = check_problem_kernel(C, d, lo, hi)
    if problem != PROBLEM_OK:
        return BAD_PROBLEM, est_k, failed, problem, 0, math.nan, EXACT_NONFINITE
    k, res, status = exact_kernel(C, d, lo, hi, u, x, max_iterations, tol, work, H)
    for j in range(x.shape[0]):
        if locked[j]:
            x[j] = 0.0
    if not finite1(x):
        return NONFINITE_X, est_k, failed, problem, k, res, status
    clamp_kernel(x, theta, theta_lo, theta_hi, vmax, speed_limit, locked)
    return DONE, est_k, failed, problem, k, res, status


def runs_compiled(controller: DMFFTCController) -> bool:
    """Whether ``controller``'s step runs in :func:`compiled_step` (its components are those).

    Exactly a :class:`ZeroingEstimator` and a non-strict :class:`ExactSolver` (a subclass may
    change what a method does), the min-norm objective and no position model.
    """
    solver = controller.solver
    return (
        controller.compiled
        and type(controller.estimator) is ZeroingEstimator
        and type(solver) is ExactSolver
        and not solver.strict
        and controller.objective is None
        and controller.position_model is None
    )


def step_compiled(
    controller: DMFFTCController,
    measurement: Measurement,
    r_d: np.ndarray,
    rd_dot: np.ndarray,
    speed_limit: np.ndarray,
) -> np.ndarray | None:
    """``controller.step_checked`` for an unchanged locked set, through :func:`compiled_step`.

    Returns:
        The command [rad/s], a new array; ``None`` (nothing done) if an input is not a
        float64 vector of its length: the Python step then checks it and says what is
        wrong, before any kernel reads it. Also ``None`` for a vector that is not a C
        array (``flags.carray``: contiguous, aligned, writeable; a strided view, or a
        read-only buffer such as ``np.frombuffer`` of a message), which the Python step
        takes: numba types those apart and would compile this kernel again for them (tens
        of seconds, inside the caller's control loop), as the warm-up does not.

    Raises:
        ValueError: If the assembled QP is malformed (as the exact solver raises it).
    """
    n, m = controller.n, controller.m
    theta, r_e = measurement.theta, measurement.position
    if not (is_vector(theta, n) and is_vector(r_e, m) and is_vector(r_d, m)
            and is_vector(rd_dot, m) and is_vector(speed_limit, n)):  # fmt: skip
        return None  # the Python step checks it (a leaf kernel does not bounds-check)
    if not (theta.flags.carray and r_e.flags.carray and r_d.flags.carray
            and rd_dot.flags.carray and speed_limit.flags.carray):  # fmt: skip
        return None  # another numba type (strided, read-only): a compile, in the loop
    est = controller.estimator
    solver = controller.solver
    assert isinstance(est, ZeroingEstimator) and isinstance(solver, ExactSolver)
    e_theta, e_r, V, W, Jh, k = est.kernel_state()
    C = controller._C
    u, work, H = solver.workspace(C.shape[0], n)
    x = np.empty(n)
    outcome, k, failed, problem, steps, res, status = compiled_step(
        theta, r_e, r_d, rd_dot, speed_limit, controller._locked,
        (e_theta, e_r, V, W, Jh), k, est.order, est.dt, est.mu2, est.min_speed,
        est.feedforward, controller._restart, controller._J_good, controller.mu1,
        controller.beta, controller.theta_lo, controller.theta_hi, controller.vmax,
        (C, controller._d, controller._lo, controller._hi), (u, x, work, H), solver.tol,
        solver.max_iterations,
    )  # fmt: skip
    if outcome == REJECTED:
        controller.rejected_measurements += 1
        controller._restart = True
        return np.zeros(n)
    controller._restart = False
    est.set_steps(k)
    controller.estimator_failures += failed
    solver.record(problem, steps, res, status)  # raises on a malformed QP
    if outcome == NONFINITE_X:  # as the Python step: hold, and count it
        controller.solver_failures += 1
        return np.zeros(n)
    return x
