"""What the streaming runtime reports of a fast-engine run: its warnings and motion check.

The fast engine (:mod:`dmfftc.engine`) leaves the runtime's health monitor out of its
compiled loop: under ``health.on_loss = "continue"`` (the only policy it runs) the monitor
changes no command. :func:`runtime_health` builds, from the loop's final state and logs, the
:class:`~dmfftc.runtime.health.Health` that ``Controller.health`` gives after the readable
loop: the configuration's warnings, the late samples, the motion check (Eq. (H1), replayed
over the logged run by :meth:`~dmfftc.runtime.health.MotionCheck.replay`) and the counters.
The runtime's health monitor (``HealthMonitor.update`` on the accepted samples) is replayed
the same way (:func:`monitor_flag`); :func:`loss_step` is the step at which the runtime calls
the run lost, where ``health.on_loss = "stop"`` makes it command zero and hold
(:meth:`dmfftc.engine_episode.PreparedEpisode.run` then runs the episode again, holding
from that step).
The tracking error's status comes from the logged series (``Result.health``), as for the
readable loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from dmfftc.engine_glue import EST_FAILURES, REJECTED
from dmfftc.engine_sensors import F_STALE_AFTER, S_OUTLIERS, S_REACQUIRED, S_STALE
from dmfftc.runtime.health import Health, MotionCheck, implausible_message, loss_message
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["loss_step", "monitor_flag", "monitor_replay", "motion_flag", "runtime_health"]


def runtime_health(config: ScenarioConfig, args: tuple[Any, ...]) -> Health:
    """The runtime's ``Controller.health`` of a run of ``config`` whose kernel ``args`` ran.

    Args:
        config: The scenario.
        args: The arguments of :func:`~dmfftc.engine_kernel._episode_kernel` after its run.

    Returns:
        The warnings in the runtime's order (a late sample's before its step's motion check),
        ``tracking_lost`` at ``t = k φ`` [s] if the motion check flagged step ``k``, else
        ``ok``.
    """
    from dmfftc.runtime.core import config_warnings
    from dmfftc.runtime.health import count_warnings

    istate, sense = args[7][2], args[9]
    si, stale_after = sense[2], float(sense[3][F_STALE_AFTER])
    warnings = config_warnings(config.estimator, config.dt, config.sensors)
    flag_k, z, limit = motion_flag(config, args)
    late = sense[19]
    lost: tuple[str, float | None, str] = ("ok", None, "")
    lost_k, start, threshold, need = monitor_flag(config, args)
    if lost_k >= 0 and (flag_k < 0 or lost_k <= flag_k):  # the monitor's update comes first
        lost = ("tracking_lost", start, loss_message(threshold, need, start))
    for k in np.flatnonzero(np.isfinite(late) | (np.arange(late.shape[0]) == flag_k)):
        if np.isfinite(late[k]):  # the gate's warning comes before the step's motion check
            gap = float(late[k])
            line = (f"measurements arrived late: a gap of {gap:.3g} s > safety.stale_after = "
                    f"{stale_after:.3g} s (see counts['late'])")  # fmt: skip
            if line not in warnings:
                warnings.append(line)
        if k == flag_k:  # Controller.step: HealthMonitor.implausible at t = k φ
            t = int(k) * config.dt
            line = implausible_message(t, z, limit)
            if line not in warnings:
                warnings.append(line)
            if lost[0] == "ok":  # HealthMonitor.implausible: the status of the first loss
                lost = ("tracking_lost", t, line)
    counts = {"nonfinite": int(istate[REJECTED]), "outlier": int(si[S_OUTLIERS]),
              "stale": int(si[S_STALE]), "reacquired": int(si[S_REACQUIRED]),
              "estimator_failures": int(istate[EST_FAILURES])}  # fmt: skip
    return Health(*lost, tuple(warnings + count_warnings(counts)))


def motion_flag(config: ScenarioConfig, args: tuple[Any, ...]) -> tuple[int, float, float]:
    """The runtime's motion check (Eq. (H1)) over the logged run: ``(k, z, limit)``, with
    ``k = -1`` and ``z = nan`` when it does not flag (``limit``: the check's threshold).

    It runs on what the runtime would have handed ``MotionCheck.update`` at each accepted
    sample: the measured angles [rad] and position [m], their stamps [s] (ideal sensors: the
    runtime's clock ``k φ``, no position stamp) and the estimate after the step [m/rad].
    """
    theta, r_e, _, J_est, _ = args[8]
    sense = args[9]
    N = J_est.shape[0] - 1
    sensed = not config.sensors.ideal
    theta_m, r_m = (sense[17], sense[18]) if sensed else (theta, r_e)
    if sensed:
        tm, pt = sense[21][:N], sense[22][:N]
    else:
        tm, pt = np.arange(N) * config.dt, np.full(N, np.nan)
    check = MotionCheck(config.dt, config.sensors.position_noise, config.sensors.joint_noise)
    k, z = check.replay(sense[20][:N], tm, pt, theta_m[:N], r_m[:N], J_est[1:])
    return k, z, check.limit


def monitor_flag(config: ScenarioConfig, args: tuple[Any, ...]) -> tuple[int, float, float, int]:
    """The runtime's ``HealthMonitor.update`` over the logged run: ``(k, start, threshold,
    need)``, ``k`` the step at which it first returns True (``-1``: never), ``start`` [s]
    the start of that run of errors (``nan``: none), ``threshold`` [mm] and ``need``.

    The runtime feeds the monitor ``‖p_d − r‖`` [mm] of each accepted sample (the measured
    position, the first three coordinates summed in order, as ``_distance3``); a run counts
    accepted samples above the threshold (a rejected sample neither counts nor breaks it).
    """
    hc, dt = config.health, config.dt
    P, sense = args[1][0], args[9]
    r_m = args[8][1] if config.sensors.ideal else sense[18]
    threshold = hc.threshold_mm(config.sensors.position_noise)
    need = max(1, math.ceil(hc.loss_persistence / dt - 1e-9))
    k, first = monitor_replay(sense[20], P, r_m, threshold, need)
    return int(k), (math.nan if k < 0 else float(first * dt)), threshold, need


# nogil: a campaign's threads (dmfftc.batch_pool) build their episodes' results at once
@njit(cache=True, nogil=True)
def monitor_replay(accepted, P, r, threshold, need):  # type: ignore[no-untyped-def]
    """``HealthMonitor.update`` over steps ``0..N−1``: ``(k, first)``, the step at which it
    first returns True and the first step of that run, or ``(-1, -1)``.

    ``accepted`` (N+1,): whether the gate passed each sample; ``P``, ``r`` (N+1, ≥3): the
    desired and measured positions [m]; ``threshold`` [mm]; ``need`` samples. The error is
    the runtime's ``1e3 · _distance3(p_d, r)`` (the same sums in the same order).
    Hand-written, as everything that runs inside numba.
    """
    run, first = 0, -1
    for k in range(P.shape[0] - 1):
        if not accepted[k]:
            continue
        s = 0.0
        for i in range(3):
            d = P[k, i] - r[k, i]
            s += d * d
        if 1e3 * math.sqrt(s) <= threshold:  # a non-finite error is above
            run = 0
            continue
        if run == 0:
            first = k
        run += 1
        if run == need:
            return k, first
    return -1, -1


def loss_step(config: ScenarioConfig, args: tuple[Any, ...], end: int) -> int:
    """The first step before ``end`` at which the runtime calls the logged run lost (its
    monitor or its motion check, Eq. (H1)), or ``-1``.

    ``end``: the steps logged (a run that raised at step ``end`` had not updated the
    monitor there).
    """
    k_monitor = monitor_flag(config, args)[0]
    k_motion = motion_flag(config, args)[0]
    found = [k for k in (k_monitor, k_motion) if 0 <= k < end]
    return min(found) if found else -1
