"""The steps of the fast engine's commonest episode as one leaf kernel (issue 13).

:func:`plain_steps` runs the steps of :func:`dmfftc.engine_kernel._episode_kernel` for an
episode with ideal sensors, the zeroing estimator (DS-I/DS-II), either solver (``lvi`` or
``exact``) and the controller told the faults (``detect = false``): the paper scenarios and
the ideal campaigns.
It is the same loop body, the same kernels called in the same order on the same arrays (the
results are the same bits, tested against the readable loop), compiled as a leaf kernel
(:data:`dmfftc.kernel_options.LEAF`): the general loop keeps numba's reference counting
because it allocates its scratch and the detector's settling allocates. The small kernels
of the body (the gate, the QP assembly, the clamp, the plant step, DS-I/DS-II's update and
the array copies) are inlined into it
(numba's ``inline="always"`` on the same Python source): a call of a compiled function
passes each array field by field, which cost more than these kernels' own work. On ideal
sensors the sensing after a plant step is a copy (what
:func:`~dmfftc.engine_sensors.sense_kernel` does for them) and the gate's record of the sent
command is :func:`~dmfftc.runtime.guard.gate_sent_kernel` plus the clock (what
:func:`~dmfftc.engine_sensors.sent_kernel` does) on the arrays unpacked once.
Measured side by side (paper-B, 20 000 steps, CPU time, the shared 2-core machine at load 2):
21.0–21.8 ms before, 13.8–14.1 ms with it (docs/performance.md). Hand-written loops, as
everything that runs inside numba.
"""

from __future__ import annotations

from numba import njit

from dmfftc.controller import assemble_qp
from dmfftc.engine_glue import (
    BAD_PROBLEM,
    CHART,
    DONE,
    RANK_CHECK,
    SOLVER_LVI,
    copy1,
    copy2,
    exact_solve,
    finite1,
    finite2,
    lvi_solve,
    plant_step,
    put1,
    put2,
    reset_estimator,
    same1,
    take1,
)
from dmfftc.engine_sensors import (
    ACCEPTED,
    F_CLOCK,
    F_LAST_GAP,
    F_STALE_AFTER,
    NONFINITE,
    gate_kernel,
)
from dmfftc.estimator.zeroing import zeroing_update
from dmfftc.kernel_options import LEAF
from dmfftc.runtime.guard import gate_sent_kernel
from dmfftc.runtime.safety import clamp_kernel
from dmfftc.solver.base import PROBLEM_OK, check_problem_kernel

__all__ = ["plain_steps"]

# The small kernels of the loop body inlined (numba IR): the same source, the same arithmetic.
_assemble_qp = njit(inline="always")(assemble_qp.py_func)
_clamp = njit(inline="always")(clamp_kernel.py_func)
_sent = njit(inline="always")(gate_sent_kernel.py_func)
_gate = njit(inline="always")(gate_kernel.py_func)
_plant = njit(inline="always")(plant_step.py_func)
_zeroing = njit(inline="always")(zeroing_update.py_func)


@njit(**LEAF)
def plain_steps(  # type: ignore[no-untyped-def]
    dh,
    path,
    limits,
    fpar,
    ipar,
    plant,
    est,
    ctrl,
    out,
    sense,
    want,
    scratch,
    k,
    counts,
    last_res,
):
    """Steps ``k..N`` of :func:`~dmfftc.engine_kernel._episode_kernel` (see the module).

    Args:
        dh, path, limits, fpar, ipar, plant, est, ctrl, out, sense: As for
            :func:`~dmfftc.engine_kernel._episode_kernel`; the sensors ideal, no fused
            estimator, no detector, ``ipar[3]`` either solver.
        want: The locked set the controller is told at this step (the detector's ``T_WANT``).
        scratch: ``(C, d, H, lo, hi, x, v, rd, vd, slim, u, work, y)`` of the general
            loop: ``u`` the exact solver's multipliers, ``y`` the LVI solver's ``[x; u]``.
        k: First step (not a resumed one: its rank check is the general loop's).
        counts: ``[plant_k, est_k, restart, rejected, failures]`` in, updated in place.
        last_res: The residual [1] of the last solve so far.

    Returns:
        ``(code, k, problem, last_res)``: ``DONE``, ``RANK_CHECK`` at step ``k``
        (measurement and estimate done) or ``BAD_PROBLEM`` with the problem code; the
        residual [1] of the last solve.
    """
    P, Vd, locked_tl, limit_tl, gain_tl, changes = path
    dt, mu1, beta, mu2, min_speed, tol = fpar[0], fpar[1], fpar[2], fpar[3], fpar[4], fpar[5]
    order, feedforward, taylor_zhang = ipar[0], ipar[1] != 0, ipar[2] != 0
    lvi, max_iterations = ipar[3] == SOLVER_LVI, ipar[4]
    theta, _, pos, plant_locked, plant_limit, plant_gain, _, _ = plant
    J = est[4][0]
    locked, _, istate, _, J_good = ctrl
    theta_out, r_e_out, command, J_est, residual = out
    sf, mtheta, mpos, theta_ref = sense[3], sense[7], sense[8], sense[14]
    moved, cmd_sum, speed = sense[11], sense[12], sense[13]
    known_locked, known_limit, late_gap, accepted = sense[15], sense[16], sense[19], sense[20]
    C, d, H, lo, hi, x, v, rd, vd, slim, u, work, y = scratch
    lower, upper, vmax = limits
    n, N = theta.shape[0], P.shape[0] - 1
    plant_k, est_k, restart = counts[0], counts[1], counts[2] != 0
    rejected, failures = counts[3], counts[4]
    code, problem = DONE, PROBLEM_OK
    while True:
        put1(theta, theta_out, k)
        put1(pos, r_e_out, k)
        if k == N:
            break
        if changes[k]:  # KinematicPlant.set_faults, Controller.set_known_faults
            for j in range(n):
                plant_locked[j] = locked_tl[k, j]
                plant_limit[j] = limit_tl[k, j]
                plant_gain[j] = gain_tl[k, j]
                known_locked[j] = locked_tl[k, j]
                known_limit[j] = limit_tl[k, j]
        verdict = _gate(mtheta, mpos, dt, sense)  # Controller.step: the gate
        if verdict == ACCEPTED:
            copy1(mtheta, theta_ref)
            if sf[F_LAST_GAP] > sf[F_STALE_AFTER]:  # Controller.step: "arrived late"
                late_gap[k] = sf[F_LAST_GAP]
        ok = verdict == ACCEPTED
        accepted[k] = ok  # for the motion check after the loop (motion_replay)
        if ok:
            take1(locked_tl, k, want)
        if verdict == NONFINITE:  # DMFFTCController.step: command 0, restart later
            rejected += 1
            restart = True
        elif not ok:  # an outlier or a stale sample: Controller.step rejects it
            restart = True
        elif restart:  # Estimator.restart_differences
            reset_estimator(est, mtheta, mpos, J)
            est_k, restart = 0, False
        else:
            est_k = _zeroing(mtheta, mpos, est[0], est[1], est[2], est[3], est[4], est_k,
                             order, dt, mu2, min_speed, feedforward)  # fmt: skip
        if ok and finite2(J):
            copy2(J, J_good)
        elif ok:  # DMFFTCController.step: back to the last finite estimate
            failures += 1
            reset_estimator(est, mtheta, mpos, J_good)
            est_k = 0
        if ok and not same1(want, locked):
            code = RANK_CHECK
            break
        if ok:
            take1(P, k, rd)
            take1(Vd, k, vd)
            take1(limit_tl, k, slim)
            _assemble_qp(J, locked, rd, vd, mpos, mtheta, mu1, beta, lower, upper, vmax, slim,
                        C, d, lo, hi)  # fmt: skip
            if not finite1(d):
                problem = check_problem_kernel(C, d, lo, hi)
                code = BAD_PROBLEM
                break
            if lvi:
                last_res = lvi_solve(C, d, lo, hi, y, x, istate, max_iterations, tol, work)
            else:
                last_res = exact_solve(C, d, lo, hi, u, x, istate, max_iterations, tol, work, H)
            for j in range(n):
                if locked[j]:
                    x[j] = 0.0
        if not (ok and finite1(x)):
            for j in range(n):
                x[j] = 0.0
        # Controller._send: the safety clamp at the last accepted sample, then the gate's record
        _clamp(x, theta_ref, lower, upper, vmax, known_limit, known_locked)
        _sent(x, dt, speed, cmd_sum, moved)  # sent_kernel
        sf[F_CLOCK] += dt
        put1(x, command, k)
        residual[k] = last_res
        put2(J, J_est, k + 1)
        charted = _plant(x, plant, dh, plant_k, dt, taylor_zhang, v)
        copy1(theta, mtheta)  # sense_kernel on ideal sensors
        copy1(pos, mpos)
        plant_k += 1
        k += 1
        if not charted:  # the pose task's chart is singular: the readable plant raises
            code = CHART
            break
    counts[0], counts[1], counts[2] = plant_k, est_k, 1 if restart else 0
    counts[3], counts[4] = rejected, failures
    return code, k, problem, last_res
