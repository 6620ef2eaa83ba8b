"""The fused filter's settings from a scenario's declared sensors (:mod:`.fused`).

:func:`dmfftc.estimator.build_estimator` gives a ``fused`` estimator the options of
:func:`sensor_options` (the declared noise, the replay window, the babbling variance) and the
:func:`default_structure` of its Jacobian model; a scenario's ``[estimator.params]`` override
both.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from dmfftc.sensors import SensorConfig

__all__ = ["STRUCTURE_OPTIONS", "default_structure", "sensor_options"]


def sensor_options(sensors: SensorConfig, dt: float, babble_step: float) -> dict[str, float]:
    """The fused filter's noise options from a scenario's declared sensors.

    ``position_noise`` σr, ``joint_noise`` σθ, the replay window ``history`` (latency
    plus one camera period, [s]) and ``p0``, the variance of a forward-difference
    babbling estimate ``2(σr² + σθ²)/Δθ_b²`` plus a floor of 1e-6 (m/rad)², at most
    the default ``p_max`` (1 (m/rad)²).
    """
    rate = sensors.camera_rate
    period = 1.0 / rate if rate is not None else dt
    latency = sensors.camera_latency + sensors.camera_latency_samples * period
    return {
        "position_noise": sensors.position_noise,
        "joint_noise": sensors.joint_noise,
        "history": latency + period,
        "p0": min(
            1e-6 + 2.0 * (sensors.position_noise**2 + sensors.joint_noise**2) / babble_step**2,
            1.0,
        ),
    }


#: Options that choose the fused filter's model of how ``J`` changes: given any of them, the
#: default structure (:func:`default_structure`) is not applied.
STRUCTURE_OPTIONS = ("structure", "hessian", "drift_rate")


def default_structure(sensors: SensorConfig, params: Mapping[str, Any], task_dim: int) -> str:
    """The fused filter's default ``structure`` for the declared sensors and the task's m.

    ``"revolute"`` (Eqs. (F8)–(F10)) where both the camera and the encoders are declared
    noisy (σr > 0 and σθ > 0), the task is the 3-D position task (the revolute chain models
    a position Jacobian: ``task_dim = 3``) and ``params`` choose none of
    :data:`STRUCTURE_OPTIONS`; ``"none"`` otherwise (the pose task among them). Measured
    (docs/estimators.md, "A revolute chain's Jacobian"):
    with both noises the structure brings paper-B, iiwa14-B and paper-G from 0.028–0.030 mm
    to 0.017–0.020 mm (median of seeds 0–9); with noise-free encoders it is also better in
    RMSE but several times slower than the per-axis filter in the compiled engine (see
    ``benchmarks/real_sensors.py``), so the default there stays the per-axis filter (set
    ``structure = "revolute"`` to trade speed for accuracy; the recorded camera-noise results
    keep their meaning); with a noise-free camera (σr = 0) it is worse (0.003–0.012 against
    0.002–0.003 mm).
    """
    noisy = sensors.position_noise > 0 and sensors.joint_noise > 0
    chosen = any(k in params for k in STRUCTURE_OPTIONS)
    return "revolute" if noisy and task_dim == 3 and not chosen else "none"
