"""Model-free Jacobian estimators, chosen by name."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.estimator.babbling import motor_babbling
from dmfftc.estimator.base import Estimator
from dmfftc.estimator.broyden import BroydenEstimator
from dmfftc.estimator.kalman import KalmanEstimator
from dmfftc.estimator.rls import RLSEstimator
from dmfftc.estimator.zeroing import ZeroingEstimator

__all__ = [
    "ESTIMATORS",
    "BroydenEstimator",
    "Estimator",
    "KalmanEstimator",
    "RLSEstimator",
    "ZeroingEstimator",
    "available_estimators",
    "estimator_options",
    "make_estimator",
    "motor_babbling",
]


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
    }
)
_OPTIONS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "ds1": ("mu2", "min_speed", "feedforward"),
        "ds2": ("mu2", "min_speed", "feedforward"),
        "broyden": ("gain", "mu2", "min_speed"),
        "kalman": ("q", "r", "p0", "p_max", "noise_at_rest", "min_speed"),
        "rls": ("forgetting", "p0", "p_max", "min_speed"),
    }
)


def available_estimators() -> list[str]:
    """Names accepted by :func:`make_estimator`."""
    return sorted(ESTIMATORS)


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
    ``"broyden"`` (:class:`BroydenEstimator`), ``"kalman"`` (:class:`KalmanEstimator`)
    or ``"rls"`` (:class:`RLSEstimator`); docs/estimators.md compares them.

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
