"""Model-free Jacobian estimators, chosen by name."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.estimator.babbling import motor_babbling
from dmfftc.estimator.base import Estimator
from dmfftc.estimator.broyden import BroydenEstimator
from dmfftc.estimator.fused import FusedEstimator
from dmfftc.estimator.fused_defaults import default_structure, sensor_options
from dmfftc.estimator.kalman import KalmanEstimator
from dmfftc.estimator.rls import RLSEstimator
from dmfftc.estimator.zeroing import ZeroingEstimator

if TYPE_CHECKING:
    from dmfftc.scenario.parts import EstimatorConfig
    from dmfftc.sensors import SensorConfig

__all__ = [
    "AUTO",
    "ESTIMATORS",
    "BroydenEstimator",
    "Estimator",
    "EstimatorWarning",
    "FusedEstimator",
    "KalmanEstimator",
    "RLSEstimator",
    "ZeroingEstimator",
    "available_estimators",
    "build_estimator",
    "estimator_choice_warnings",
    "estimator_options",
    "make_estimator",
    "motor_babbling",
    "resolve_estimator",
    "sensor_options",
    "warn_estimator_choice",
]


class EstimatorWarning(UserWarning):
    """An estimator setting that is known to work badly with the declared sensors."""


#: The estimator kind that means "pick for me" (see :func:`resolve_estimator`).
AUTO = "auto"
#: What ``auto`` resolves to on ideal sensors (the paper's DS-I) and on declared noise.
AUTO_IDEAL, AUTO_NOISY = "ds1", "fused"
#: Estimators that difference raw measurements: they warn when noise is declared.
DIFFERENCING = ("ds1", "ds2", "broyden")


def _ds(order: int) -> Callable[..., Estimator]:
    def make(
        dt: float, mu2: float = 100.0, min_speed: float = 1e-5, feedforward: bool = True
    ) -> Estimator:
        return ZeroingEstimator(
            dt=dt, mu2=mu2, order=order, min_speed=min_speed, feedforward=feedforward
        )

    return make


ESTIMATORS: Mapping[str, Callable[..., Estimator]] = MappingProxyType(
    {
        "ds1": _ds(1),
        "ds2": _ds(2),
        "broyden": BroydenEstimator,
        "kalman": KalmanEstimator,
        "rls": RLSEstimator,
        "fused": FusedEstimator,
    }
)
_OPTIONS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "ds1": ("mu2", "min_speed", "feedforward"),
        "ds2": ("mu2", "min_speed", "feedforward"),
        "broyden": ("gain", "mu2", "min_speed"),
        "kalman": ("q", "r", "p0", "p_max", "noise_at_rest", "min_speed", "hessian", "p_hessian"),
        "rls": ("forgetting", "p0", "p_max", "min_speed"),
        "fused": (
            "position_noise",
            "joint_noise",
            "drift",
            "position_drift",
            "p0",
            "p_position",
            "p_max",
            "history",
            "drift_rate",
            "p_rate",
            "joint_slip",
            "track",
            "hessian",
            "p_hessian",
            "frame_weight",
            "structure",
            "axis_noise",
            "p_axis",
        ),
    }
)


def available_estimators() -> list[str]:
    """Names accepted by :func:`make_estimator`."""
    return sorted(ESTIMATORS)


def resolve_estimator(kind: str, sensors: SensorConfig) -> str:
    """The estimator ``kind`` stands for: ``auto`` is ``fused`` when the sensors declare
    noise, a camera rate or a latency, and ``ds1`` on ideal sensors; any other name is
    itself."""
    if kind != AUTO:
        return kind
    return AUTO_IDEAL if sensors.ideal else AUTO_NOISY


def estimator_choice_warnings(
    config: EstimatorConfig, kind: str, sensors: SensorConfig, dt: float
) -> list[str]:
    """The texts of :func:`warn_estimator_choice` (also kept in a run's ``warnings``)."""
    out = []
    noisy = sensors.position_noise > 0 or sensors.joint_noise > 0
    if config.kind != AUTO and kind in DIFFERENCING and noisy:
        out.append(
            f"estimator '{kind}' differences noisy samples (sensors.position_noise = "
            f"{sensors.position_noise:g} m, joint_noise = {sensors.joint_noise:g} rad); "
            f'estimator.kind = "fused" (or "auto") filters them'
        )
    if kind == "fused" and config.filter_tau > 0:
        out.append(
            f'estimator.filter_tau = {config.filter_tau:g} s in front of "fused": the fused '
            f"filter then sees low-passed samples without their time stamps or the commands, "
            f"and the controller tracks the raw sample, not the fused position; set "
            f"filter_tau = 0 (the fused filter does the filtering)"
        )
    if config.filter_tau > 5.0 * dt:
        out.append(
            f"estimator.filter_tau = {config.filter_tau:g} s is above 5φ = {5.0 * dt:g} s: "
            f"the delayed estimate loses the path on some seeds; lower it"
        )
    return out


def warn_estimator_choice(
    config: EstimatorConfig, kind: str, sensors: SensorConfig, dt: float
) -> None:
    """Warn (:class:`EstimatorWarning`) on a choice measured to fail (issue 9).

    An explicit differencing estimator (``ds1``, ``ds2``, ``broyden``) with declared
    position or joint noise, a prefilter ``filter_tau`` above 5φ (0.02 s already
    failed on some seeds at φ = 1 ms, 0.1 s on all), and any prefilter in front of
    ``fused``: :class:`~dmfftc.estimator.filtered.FilteredEstimator` feeds its inner
    estimator through ``update`` alone, so the fused filter's r̂, its frame time stamps and
    the commands it predicts the joints with are dropped.
    """
    for text in estimator_choice_warnings(config, kind, sensors, dt):
        warnings.warn(text, EstimatorWarning, stacklevel=2)


def _known(name: str) -> None:
    if name not in ESTIMATORS:
        raise UnknownNameError(
            f"estimator '{name}' is unknown; valid: {', '.join(available_estimators())}"
        )


def estimator_options(name: str) -> tuple[str, ...]:
    """The option names :func:`make_estimator` accepts for estimator ``name``."""
    _known(name)
    return _OPTIONS[name]


def make_estimator(name: str, dt: float, **options: Any) -> Estimator:
    """An estimator by name.

    ``"ds1"``/``"ds2"`` (the paper's DS-I/DS-II, :class:`ZeroingEstimator`),
    ``"broyden"`` (:class:`BroydenEstimator`), ``"kalman"`` (:class:`KalmanEstimator`),
    ``"rls"`` (:class:`RLSEstimator`) or ``"fused"`` (:class:`FusedEstimator`);
    docs/estimators.md compares them. ``"auto"`` must be resolved first
    (:func:`resolve_estimator`).

    Raises:
        UnknownNameError: ``name`` is not registered.
        ConfigError: an option is unknown for this estimator or out of range.
    """
    _known(name)
    bad = sorted(set(options) - set(_OPTIONS[name]))
    if bad:
        raise ConfigError(
            f"estimator '{name}': unknown option '{bad[0]}'; allowed: {', '.join(_OPTIONS[name])}"
        )
    return ESTIMATORS[name](dt, **options)


def build_estimator(
    config: EstimatorConfig, sensors: SensorConfig, dt: float, task_dim: int
) -> Estimator:
    """The estimator of a scenario: ``config.kind`` resolved against the declared sensors.

    ``auto`` becomes ``fused`` or ``ds1`` (:func:`resolve_estimator`); ``fused`` gets its
    noise options from ``sensors`` (:func:`sensor_options`; ``config.params`` override
    them, and the default structure of :func:`default_structure` for ``task_dim``, the
    task's m); a choice measured to fail warns (:func:`warn_estimator_choice`); a prefilter
    ``filter_tau > 0`` wraps the result. The one place a scenario's estimator is made
    (``simulation.build_controller``; the runtime's core should call it too).

    Raises:
        UnknownNameError: the kind is not registered.
        ConfigError: an option is unknown for the estimator or out of range.
    """
    from dataclasses import replace

    from dmfftc.estimator.filtered import FilteredEstimator

    kind = resolve_estimator(config.kind, sensors)
    options = (config if kind == config.kind else replace(config, kind=kind)).options()
    if kind == "fused":
        defaults: dict[str, Any] = dict(sensor_options(sensors, dt, config.babble_step))
        if default_structure(sensors, options, task_dim) == "revolute":
            defaults["structure"] = "revolute"
        options = {**defaults, **options}
    warn_estimator_choice(config, kind, sensors, dt)
    try:
        estimator = make_estimator(kind, dt, **options)
    except ConfigError as exc:
        if config.kind != AUTO:
            raise
        why = "ideal sensors" if kind == AUTO_IDEAL else "sensors with noise or a camera"
        raise ConfigError(
            f'estimator.kind = "auto" chose {kind!r} ({why}): {exc}; set estimator.kind'
        ) from None
    if config.filter_tau > 0:
        estimator = FilteredEstimator(estimator, dt, config.filter_tau)
    return estimator
