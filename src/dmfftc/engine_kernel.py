"""The compiled control loop of the fast engine (:mod:`dmfftc.engine`): one numba function.

:func:`_episode_kernel` runs the steps of :func:`dmfftc.simulation.simulate` on the package's
own kernels (:func:`~dmfftc.robot.dh_position`, :func:`~dmfftc.estimator.zeroing.zeroing_update`,
:func:`~dmfftc.controller.assemble_qp`, :func:`~dmfftc.solver.lvi.lvi_kernel`,
:func:`~dmfftc.solver.exact.exact_kernel`) with the glue of ``DMFFTCController.step``, the
solver wrappers and ``KinematicPlant.step``; :mod:`dmfftc.engine` prepares its arguments and
runs it, :mod:`dmfftc.batch` runs many of them at once on threads (it releases the GIL).
Hand-written loops, as everything that runs inside numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dmfftc.controller import assemble_qp
from dmfftc.engine_detect import (
    T_DI,
    T_LAST,
    T_QLIM,
    T_WANT,
    detect_command,
    detect_log,
    detect_track,
)
from dmfftc.engine_fused import (
    fused_commanded,
    fused_jacobian,
    fused_observe,
    fused_reset,
    fused_restart,
)
from dmfftc.engine_glue import (
    BAD_PROBLEM,
    CHART,
    DIVERGED,
    DONE,
    EST_FAILURES,
    EST_K,
    HOLD,
    PLANT_K,
    RANK_CHECK,
    REJECTED,
    RESTART,
    SOLVER_LVI,
    SOLVER_PINV,
    copy_array,
    exact_solve,
    fault_rows,
    finite_array,
    lvi_solve,
    objective_scratch,
    plant_step,
    prefilter,
    prefilter_start,
    put_at,
    reset_estimator,
    same_mask,
    secant_start,
    take_row,
)
from dmfftc.engine_plain import plain_steps
from dmfftc.engine_sensors import (
    ACCEPTED,
    F_HELD_T,
    F_LAST_GAP,
    F_STALE_AFTER,
    F_TIME,
    NONFINITE,
    S_SENSED,
    gate_kernel,
    sense_kernel,
    sent_kernel,
)
from dmfftc.engine_settle import detect_settle
from dmfftc.estimator.broyden import broyden_update
from dmfftc.estimator.kalman import kalman_hessian_update, kalman_update
from dmfftc.estimator.rls import rls_update
from dmfftc.estimator.zeroing import zeroing_update
from dmfftc.objective.kernels import (
    OBJ_NONE,
    OBJ_SMOOTH,
    objective_command,
    objective_preference,
    objective_problem,
)
from dmfftc.pseudoinverse import pinv_kernel
from dmfftc.robot import dh_position, dh_position_jacobian
from dmfftc.runtime.safety import clamp_kernel
from dmfftc.solver.base import PROBLEM_OK, check_problem_kernel

#: The gate's verdict while the runtime holds (none of engine_sensors' verdicts).
_HELD = -1


# nogil: the threads of dmfftc.batch_pool run one episode each in this kernel at the same time
@njit(cache=True, nogil=True)
def _episode_kernel(  # type: ignore[no-untyped-def]
    dh, path, limits, fpar, ipar, plant, est, ctrl, out, sense, fz, det, ob, k0, resume
):
    """Steps ``k0..N`` of :func:`~dmfftc.simulation.simulate`, all state updated in place.

    Args:
        dh: The plant robot's ``DHRobot.dh_arrays``: ``(a, [cos α; sin α], d, offset, sign)``.
        path: ``(r_d, ṙ_d, locked, speed_limit, effectiveness, changes)``: the desired path
            [m], [m/s] (N+1, m), the known joint condition (N+1, n) and where it changes.
        limits: The controller's ``(θ⁻, θ⁺, θ̇⁺)`` [rad, rad, rad/s], (n,) each.
        fpar: ``[φ [s], μ1 [1/s], β [1/s], μ2 [1/s], min_speed [rad/s], solver tol, α, γ, λ,
            p_max, p0, qφ, r, hessian², p_hessian, damping]``: ``α = 1 − exp(−φ/τ)`` of the
            prefilter (``estimator.filter_tau = τ``; 0: none), ``γ`` Broyden's gain, RLS's
            forgetting factor, RLS's or Kalman's bounds of ``P``, Kalman's process noise per
            gap, measurement variance and Hessian walk (:mod:`dmfftc.engine_estimator`), and
            the pseudoinverse baseline's damping [m].
        ipar: ``[order, feedforward, taylor_zhang, solver (0 lvi, 1 exact, 2 the
            pseudoinverse baseline), iterations, fused, secant, noise_at_rest, open_loop]``:
            ``fused`` 1 runs the fused estimator (``fz``) instead of ``est``, ``secant`` 1
            Broyden's, 2 RLS's, 3 Kalman's and 4 Kalman's with the Hessian state on ``est``
            instead of DS-I/DS-II, 5 the model's Jacobian (the model-based baselines;
            ``open_loop``: its ``feedback = "model"``, the error term on ``f_model(θ)``;
            ``noise_at_rest``: Kalman's setting).
        plant: ``(θ [rad], (θ_{k−1}; θ_{k−2}), r_e [m], locked, speed_limit, effectiveness,
            frames, [R₀; scratch])``: the last two the pose task's (n + 1, 4, 4) and (2, 3, 3)
            (placeholders on the position task; ``RecordingPlant.pose_state``).
        est: ``(θ, r, V, W, Jh, fq, fr, P, P2, Ph, Hp, g, idx, *model, frames)``:
            ``zeroing_update``'s state, then
            the prefilter's two stages of the angles (2, n) and the position (2, m) ((2, 0)
            without a prefilter: ``FilteredEstimator`` around the estimator), then RLS's or
            Kalman's ``P`` (n, n) and scratch ((0, 0), (0,) for the others; Kalman's ``P2``
            (0, 0)), then the Kalman filter's Hessian state ``Hp``, its scratch ``g`` and
            ``packed_index`` (its ``P`` (s, s), ``P2`` and ``Ph`` its scratch ``A``, ``Σg``),
            then the model-based baseline's DH arrays (the plant's when not model-based) and
            the frames' scratch (n + 1, 4, 4): :mod:`dmfftc.engine_estimator`.
        ctrl: ``(locked, ybuf, istate, fstate, J_good)``: the controller's locked set, the
            solver's warm start (lvi ``[x; u]``, exact ``u``; length 2n + m), the integer
            state (slots ``PLANT_K`` ...; ``SOL_N``, ``SOL_P``: ``n``, ``p`` of the last
            solve, ``n = −1`` for none or after a failed exact solve), ``[residual of the last
            solve]`` and the last finite estimate.
        out: The Result arrays ``(theta, r_e, command, J_est, residual)``, filled in place.
        sense: The sensors, the runtime's measurement gate and safety clamp
            (:mod:`dmfftc.engine_sensors`): ``(σθ z, σr z, si, sf, pending times, pending
            samples, held sample, measured θ, measured r, gate θ, gate r, gate |motion|,
            gate Σ motion, gate speeds, clamp θ, known locked, known speed limits,
            measured θ log, measured r log, gap before each late sample, whether each sample
            passed the gate, its stamps Measurement.t and .position_t)``.
        fz: The ``fused`` estimator's state (:mod:`dmfftc.engine_fused`), when ``ipar[5]``.
        det: The detector's state (:mod:`dmfftc.engine_detect`; ``detect = true`` when its
            ``di[0]``), and the locked set and speed limits the QP gets.
        ob: The objective of QP2 (:mod:`dmfftc.objective.kernels`): ``([code, solves so
            far], par, freqs, θ⁻, θ⁺, θ̇⁺, last command)``; code ``OBJ_NONE``: min-norm.
        k0: First step.
        resume: Step ``k0`` passed its rank check (measurement and estimate already done):
            install the new locked set and go on.

    Returns:
        ``(code, k, problem)``: ``DONE``; ``RANK_CHECK`` at step ``k`` (``Jh[0]`` is its
        estimate: check it, then call again from ``k`` with ``resume``); or ``BAD_PROBLEM``
        and the code of :func:`~dmfftc.solver.base.check_problem_kernel`; or ``DIVERGED``
        at step ``k``: the detector's rank check found the Jacobian estimate blown up; or
        ``CHART`` after the plant step of step ``k − 1``: the pose task's chart is singular.
    """
    P, Vd, locked_tl, limit_tl, gain_tl, changes = path
    dt, mu1, beta, mu2, min_speed, tol = fpar[0], fpar[1], fpar[2], fpar[3], fpar[4], fpar[5]
    alpha, gain = fpar[6], fpar[7]  # the prefilter's 1 − exp(−φ/τ) (0: none), Broyden's γ
    lam, p_max, p0 = fpar[8], fpar[9], fpar[10]  # RLS's λ; RLS's or Kalman's P bound and P0
    qdt, rvar, at_rest = fpar[11], fpar[12], ipar[7] != 0  # Kalman's qφ, r and noise_at_rest
    hessian2, p_hessian = fpar[13], fpar[14]  # Kalman's Hessian state: hessian², its P bound
    secant = ipar[6]  # 1 Broyden, 2 RLS, 3 Kalman, 4 Kalman + H, 5 the model's J, else DS-I/-II
    model = secant == 5  # the model-based baseline: ModelJacobian, est[13:19] (engine_estimator)
    mdh, frames = (est[13], est[14], est[15], est[16], est[17]), est[18]
    order, feedforward, taylor_zhang = ipar[0], ipar[1] != 0, ipar[2] != 0
    theta, _, pos, plant_locked, plant_limit, plant_gain, _, _ = plant
    Jh = est[4]
    J = Jh[0]  # the estimate Ĵ_k (a view, made once: see put_at)
    locked, ybuf, istate, fstate, J_good = ctrl
    theta_out, r_e_out, command, J_est, residual = out
    mtheta, mpos, theta_ref = sense[7], sense[8], sense[14]
    known_locked, known_limit = sense[15], sense[16]
    sf = sense[3]
    fused_on = ipar[5] != 0
    detect_on = det[T_DI][0] != 0
    want, qlim = det[T_WANT], det[T_QLIM]
    rpos = fz[8] if fused_on else mpos  # the position the controller tracks
    open_loop = ipar[8] != 0  # the model-based baseline's feedback = "model": f_model(θ)
    if open_loop:
        rpos = np.empty(pos.shape[0])
    theta_meas_out, r_meas_out = sense[17], sense[18]
    # the arrays the steps index, taken out of their tuples once: a tuple's item taken in
    # the loop counts a reference at every step (numba's runtime is on in this kernel)
    late_gap, passed, stamps, held_stamps = sense[19], sense[20], sense[21], sense[22]
    stamped = sense[2][S_SENSED] != 0
    lower, upper, vmax = limits
    last_sent = det[T_LAST]
    joints, fused_int = fz[19], fz[16]
    n, m, N = theta.shape[0], pos.shape[0], P.shape[0] - 1
    plant_k, est_k, restart = istate[PLANT_K], istate[EST_K], istate[RESTART] != 0
    hold = istate[HOLD]  # health.on_loss = "stop": the step of the loss (past N: none)
    rejected, failures = istate[REJECTED], istate[EST_FAILURES]
    last_res = fstate[0]
    C, d, H = fault_rows(locked, m)
    okind, ocount = ob[0][0], ob[0][1]  # the objective (OBJ_NONE: min-norm), its solves so far
    Cs, ds, pv, sv, los, his = objective_scratch(C, n)
    lo, hi, x, v = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    rd, vd, slim = np.empty(m), np.empty(m), np.empty(n)  # this step's r_d, ṙ_d, speed limits
    u = ybuf[: C.shape[0]]  # the exact solver's multipliers (p changes only at a resume)
    work = np.empty(7 * n + 4 * (m + n))  # enough for either solver
    code, problem, k = DONE, PROBLEM_OK, k0
    # ideal sensors, DS-I/DS-II, faults told: the leaf loop of engine_plain
    plain = not (fused_on or detect_on) and secant == 0 and sense[2][S_SENSED] == 0 and alpha == 0
    plain = plain and okind == OBJ_NONE and hold > N and ipar[3] != SOLVER_PINV
    while True:
        if plain and not (resume and k == k0):
            counts = np.array([plant_k, est_k, 1 if restart else 0, rejected, failures])
            p = C.shape[0]
            y = ybuf[: n + p]  # the LVI solver's [x; u] (the exact solver's u is ybuf[:p])
            scratch = (C, d, H, lo, hi, x, v, rd, vd, slim, u, work, y)
            code, k, problem, last_res = plain_steps(
                dh, path, limits, fpar, ipar, plant, est, ctrl, out, sense, want, scratch, k,
                counts, last_res,
            )  # fmt: skip
            plant_k, est_k, restart = counts[0], counts[1], counts[2] != 0
            rejected, failures = counts[3], counts[4]
            break
        ok = True
        if not (resume and k == k0):
            put_at(theta, theta_out, k)
            put_at(pos, r_e_out, k)
            if theta_meas_out.shape[0] > 0:  # sensors that are not ideal: log what they gave
                put_at(mtheta, theta_meas_out, k)
                put_at(mpos, r_meas_out, k)
            if k == N:
                if detect_on:
                    detect_log(det, k, True)
                break
            if changes[k]:  # KinematicPlant.set_faults, Controller.set_known_faults
                plant_locked[:] = locked_tl[k]
                plant_limit[:] = limit_tl[k]
                plant_gain[:] = gain_tl[k]
                if not detect_on:  # with detect = true the controller is told nothing
                    known_locked[:] = locked_tl[k]
                    known_limit[:] = limit_tl[k]
            # Controller.step: the gate; while holding (after the loss step under on_loss =
            # "stop") no gate and no estimator: the branches below of a rejected sample
            verdict = _HELD if k > hold else gate_kernel(mtheta, mpos, dt, sense)
            if verdict == ACCEPTED:
                copy_array(mtheta, theta_ref)
                if sf[F_LAST_GAP] > sf[F_STALE_AFTER]:  # Controller.step: "arrived late"
                    late_gap[k] = sf[F_LAST_GAP]
            ok = verdict == ACCEPTED
            passed[k] = ok  # for the motion check after the loop (motion_replay)
            if stamps.shape[0] > 0:
                stamps[k], held_stamps[k] = sf[F_TIME], sf[F_HELD_T]
            if ok and detect_on:  # Controller._track: the detector, on the estimate so far
                tracked = detect_track(det, mtheta, k, k * dt, J, known_locked, vmax)
                if tracked > 0:  # the believed locks changed: settle (allocates, so apart)
                    tracked = detect_settle(det, k * dt, J, known_locked, vmax)
                if tracked < 0:
                    code = DIVERGED
                    break
            elif ok:
                take_row(locked_tl, k, want)
            if verdict == NONFINITE:  # DMFFTCController.step: command 0, restart later
                rejected += 1
                restart = True
            elif not ok:  # an outlier or a stale sample: Controller.step rejects it
                restart = True
            elif restart:  # Estimator.restart_differences
                if fused_on:
                    fused_restart(fz, mtheta, m)
                    fused_jacobian(fz, J)
                elif model:  # ModelJacobian.restart_differences: its J at θ
                    dh_position_jacobian(mtheta, *mdh, frames, J)
                else:
                    reset_estimator(est, mtheta, mpos, J)
                    prefilter_start(est[5], est[6], mtheta, mpos)
                est_k, restart = 0, False
            elif fused_on:  # FusedEstimator.observe
                fused_observe(fz, mtheta, mpos, sf[F_TIME], sf[F_HELD_T], stamped)
                fused_jacobian(fz, J)
            else:
                eth, er = mtheta, mpos
                if alpha > 0.0:  # FilteredEstimator.update: the low-passed sample to the inner
                    prefilter(est[5], est[6], mtheta, mpos, alpha)
                    eth, er = est[5][1], est[6][1]
                if secant == 1:  # BroydenEstimator.update (V[0], W[0] its scratch Δθ, Δr)
                    broyden_update(eth, er, est[0], est[1], est[2][0], est[3][0], J, gain,
                                   min_speed * dt)  # fmt: skip
                elif secant == 2:  # RLSEstimator.update (P, P2, Ph: est[7:10])
                    rls_update(eth, er, est[0], est[1], est[2][0], est[3][0], est[9], est[8], J,
                               est[7], lam, p_max, min_speed * dt)  # fmt: skip
                elif secant == 3:  # KalmanEstimator.update without the Hessian (P, Ph)
                    kalman_update(eth, er, est[0], est[1], est[2][0], est[3][0], est[9], J,
                                  est[7], qdt, rvar, p_max, min_speed * dt, at_rest)  # fmt: skip
                elif secant == 4:  # KalmanEstimator._update_hessian (Σ, A, Σg, Hp, g, idx)
                    kalman_hessian_update(eth, er, est[0], est[1], est[2][0], est[3][0], J,
                                          est[10], est[7], est[11], est[9], est[12], est[8], qdt,
                                          rvar, p_max, hessian2, p_hessian,
                                          min_speed * dt)  # fmt: skip
                elif model:  # ModelJacobian.update: J = ∂f_model/∂θ at the measured θ
                    dh_position_jacobian(mtheta, *mdh, frames, J)
                else:
                    est_k = zeroing_update(eth, er, est[0], est[1], est[2], est[3], est[4],
                                           est_k, order, dt, mu2, min_speed,
                                           feedforward)  # fmt: skip
            if ok and finite_array(J):
                copy_array(J, J_good)
            elif ok:  # DMFFTCController.step: back to the last finite estimate
                failures += 1
                if fused_on:
                    fused_reset(fz, J_good, mtheta, mpos)
                    fused_jacobian(fz, J)
                elif model:  # ModelJacobian.reset: its J at θ again
                    dh_position_jacobian(mtheta, *mdh, frames, J)
                else:
                    reset_estimator(est, mtheta, mpos, J_good)
                    prefilter_start(est[5], est[6], mtheta, mpos)
                    secant_start(est[7], est[10], p0, p_hessian)  # SecantEstimator.reset
                est_k = 0
            if ok and not same_mask(want, locked):
                code = RANK_CHECK
                break
        else:  # the rank check passed: DMFFTCController._set_locked
            locked[:] = want
            C, d, H = fault_rows(locked, m)
            Cs, ds, pv, sv, los, his = objective_scratch(C, n)
            u = ybuf[: C.shape[0]]
        if ok:
            take_row(P, k, rd)
            take_row(Vd, k, vd)
            if detect_on:  # the detector's bounds on degraded joints (Controller._track)
                copy_array(qlim, slim)
            else:
                take_row(limit_tl, k, slim)
            if open_loop:  # DMFFTCController.step: position_model(θ)
                dh_position(mtheta, *mdh, rpos)
            tracked = rpos
            if fused_on and not finite_array(rpos):  # DMFFTCController.step
                tracked = mpos  # a non-finite r̂: the raw sample
            assemble_qp(J, locked, rd, vd, tracked, mtheta, mu1, beta, lower, upper, vmax, slim,
                        C, d, lo, hi)  # fmt: skip
            # C, d, ξ± are finite and ordered by construction here (validated scenario, the
            # finite-estimate fall-back and assemble_qp), so the wrappers' check_problem_kernel
            # is not repeated; only a non-finite right-hand side is caught
            if not finite_array(d):
                problem = check_problem_kernel(C, d, lo, hi)
                code = BAD_PROBLEM
                break
            p = C.shape[0]
            qC, qd, qlo, qhi = C, d, lo, hi
            if okind != OBJ_NONE:  # solve_with_objective: the QP in y, θ̇ = p + S y
                objective_preference(okind, mtheta, ob[3], ob[4], ob[5], ocount, dt, ob[6],
                                     ob[1], ob[2], pv, sv)  # fmt: skip
                ocount += 1
                objective_problem(C, d, lo, hi, pv, sv, locked, Cs, ds, los, his)
                qC, qd, qlo, qhi = Cs, ds, los, his
            if ipar[3] == SOLVER_LVI:
                y = ybuf[: n + p]
                last_res = lvi_solve(qC, qd, qlo, qhi, y, x, istate, ipar[4], tol, work)
            elif ipar[3] == SOLVER_PINV:  # PseudoinverseController._solve (its damping: fpar[15])
                last_res = pinv_kernel(C, d, lo, hi, locked, fpar[15], m, x)
            else:
                last_res = exact_solve(qC, qd, qlo, qhi, u, x, istate, ipar[4], tol, work, H)
            if okind != OBJ_NONE:
                objective_command(pv, sv, x, x)
                if okind == OBJ_SMOOTH:  # Smooth.solved: the command before the locks' zeros
                    copy_array(x, ob[6])
            for j in range(n):
                if locked[j]:
                    x[j] = 0.0
        if not (ok and finite_array(x)):
            x[:] = 0.0
        if ok and detect_on:  # Controller._track: the degraded scaling undone, the probes
            detect_command(det, k * dt, x)
        if k == hold:  # Controller.step: lost under on_loss = "stop": command zero and hold
            x[:] = 0.0
        # Controller._send: the safety clamp at the last accepted sample, then the gate's record
        clamp_kernel(x, theta_ref, lower, upper, vmax, known_limit, known_locked)
        sent_kernel(x, dt, sense)
        if fused_on:  # FusedEstimator.commanded: the move its joint-angle filter predicts
            fused_commanded(joints, fused_int, x, dt)
        if detect_on:
            copy_array(x, last_sent)
            detect_log(det, k, False)
        put_at(x, command, k)
        residual[k] = last_res
        put_at(J, J_est, k + 1)
        charted = plant_step(x, plant, dh, plant_k, dt, taylor_zhang, v)
        sense_kernel(theta, pos, dt, sense)
        plant_k += 1
        k += 1
        if not charted:  # the pose task's chart is singular: the readable plant raises
            code = CHART
            break
    istate[PLANT_K], istate[EST_K], istate[RESTART] = plant_k, est_k, 1 if restart else 0
    istate[REJECTED], istate[EST_FAILURES] = rejected, failures
    fstate[0] = last_res
    ob[0][1] = ocount
    return code, k, problem
