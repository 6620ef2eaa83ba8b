"""What the streaming runtime reports of a fast-engine run: its warnings and motion check.

The fast engine (:mod:`dmfftc.engine`) leaves the runtime's health monitor out of its
compiled loop: under ``health.on_loss = "continue"`` (the only policy it runs) the monitor
changes no command. :func:`runtime_health` builds, from the loop's final state and logs, the
:class:`~dmfftc.runtime.health.Health` that ``Controller.health`` gives after the readable
loop: the configuration's warnings, the late samples, the motion check (Eq. (H1), replayed
over the logged run by :meth:`~dmfftc.runtime.health.MotionCheck.replay`) and the counters.
The tracking error's status comes from the logged series (``Result.health``), as for the
readable loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dmfftc.engine_glue import EST_FAILURES, REJECTED
from dmfftc.engine_sensors import F_STALE_AFTER, S_OUTLIERS, S_REACQUIRED, S_STALE
from dmfftc.runtime.health import Health, MotionCheck, implausible_message
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["motion_flag", "runtime_health"]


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
