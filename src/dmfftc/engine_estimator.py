"""The estimator's part of the fast engine's arguments (Python side).

The compiled loop (:mod:`dmfftc.engine_kernel`) mirrors these estimators, each by the kernel
its class calls, so the readable and the compiled loop share one kernel per equation:

* :class:`~dmfftc.estimator.zeroing.ZeroingEstimator` (DS-I, DS-II: ``zeroing_update``);
* :class:`~dmfftc.estimator.broyden.BroydenEstimator` (``broyden_update``);
* :class:`~dmfftc.estimator.rls.RLSEstimator` (``rls_update``);
* :class:`~dmfftc.estimator.kalman.KalmanEstimator` (``kalman_update``; with its Hessian
  state, ``kalman_hessian_update``);
* each of these behind the prefilter :class:`~dmfftc.estimator.filtered.FilteredEstimator`;
* :class:`~dmfftc.estimator.fused.FusedEstimator` (:mod:`dmfftc.engine_fused`);
* :class:`~dmfftc.estimator.model.ModelJacobian`, the model-based baseline's Jacobian of
  its kinematic model (``dh_position_jacobian``; not model-free: Sec. VI-D's comparison).

:func:`mirrored` names what the loop runs (or refuses the rest), and
:func:`estimator_arguments` hands over the estimator's settings and state as
:meth:`~dmfftc.estimator.base.Estimator.reset` left them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.estimator.base import Estimator
from dmfftc.estimator.broyden import BroydenEstimator
from dmfftc.estimator.filtered import FilteredEstimator
from dmfftc.estimator.fused import FusedEstimator
from dmfftc.estimator.kalman import KalmanEstimator
from dmfftc.estimator.model import ModelJacobian
from dmfftc.estimator.rls import RLSEstimator
from dmfftc.estimator.zeroing import ZeroingEstimator
from dmfftc.robot import DHRobot

__all__ = [
    "SECANT_BROYDEN",
    "SECANT_KALMAN",
    "SECANT_KALMAN_HESSIAN",
    "SECANT_MODEL",
    "SECANT_NONE",
    "SECANT_RLS",
    "EstimatorArguments",
    "estimator_arguments",
    "mirrored",
]

#: ``ipar[6]`` of the kernel: which update runs on ``est`` (DS-I/DS-II when none; the
#: model's Jacobian for the model-based baseline).
SECANT_NONE, SECANT_BROYDEN, SECANT_RLS, SECANT_KALMAN, SECANT_KALMAN_HESSIAN = 0, 1, 2, 3, 4
SECANT_MODEL = 5
_SECANT = {
    BroydenEstimator: SECANT_BROYDEN,
    RLSEstimator: SECANT_RLS,
    KalmanEstimator: SECANT_KALMAN,
}
#: The estimators that may sit behind the prefilter.
_INNER = (ZeroingEstimator, *_SECANT)


class EstimatorArguments(NamedTuple):
    """What the kernel needs of the estimator (units as in the classes' docstrings)."""

    fused: FusedEstimator | None  #: the fused estimator (it runs instead of ``est``), or None
    alpha: float  #: the prefilter's ``1 − exp(−φ/τ)`` (0: no prefilter)
    stages: tuple[np.ndarray, np.ndarray]  #: the prefilter's stages ((2, 0) without one)
    order: int  #: DS-I (1) or DS-II (2); 0 for the others
    feedforward: bool  #: DS-II's feed-forward term
    mu2: float  #: the zeroing gain μ2 [1/s]
    min_speed: float  #: the dead band on ‖Δθ‖/φ [rad/s]
    gain: float  #: Broyden's γ
    secant: int  #: one of the ``SECANT_*`` codes
    lam: float  #: RLS's forgetting factor λ (1 for the others)
    p_max: float  #: RLS's or Kalman's bound on ``P``
    p0: float  #: RLS's or Kalman's ``P`` after a reset is ``p0 I``
    qdt: float  #: Kalman's process noise per gap ``qφ`` [(m/rad)²]
    rvar: float  #: Kalman's measurement variance ``r`` [m²]
    at_rest: bool  #: Kalman's ``noise_at_rest``
    hessian2: float  #: Kalman's ``hessian²`` [(m/rad²)²/rad] (0: no Hessian state)
    p_hessian: float  #: Kalman's bound of a Hessian entry's variance [(m/rad²)²]
    #: ``(P, P2, Ph, Hp, g, idx)``: RLS's or Kalman's ``P`` and scratch (with the Hessian
    #: state: ``Σ``, its scratch ``A`` and ``Σg``, the packed Hessians, ``g``, the packed
    #: index); (0, 0), (0, 0), (0,), (m, 0), (0,), (0, 0) when unused
    state: tuple[np.ndarray, ...]
    #: the model-based baseline's kinematic model (``ModelJacobian.model``), else None
    model: DHRobot | None


def mirrored(estimator: Estimator) -> Estimator:
    """The estimator the compiled loop runs for ``estimator`` (the one behind a prefilter).

    Raises:
        ConfigError: the loop does not mirror ``estimator``.
    """
    inner = estimator
    if type(estimator) is FilteredEstimator and type(estimator.inner) in _INNER:
        inner = estimator.inner
    if type(inner) not in (*_INNER, FusedEstimator, ModelJacobian):
        raise ConfigError(
            "the fast engine mirrors ZeroingEstimator, BroydenEstimator, RLSEstimator, "
            "KalmanEstimator (also behind a prefilter), FusedEstimator and ModelJacobian "
            "only; use dmfftc.simulate"
        )
    return inner


def estimator_arguments(estimator: Estimator, n: int, m: int) -> EstimatorArguments:
    """The settings and state of ``estimator`` (reset already) for the kernel (``n`` joints,
    ``m`` task coordinates).

    Raises:
        ConfigError: the loop does not mirror ``estimator`` (:func:`mirrored`).
    """
    inner = mirrored(estimator)
    alpha, stages = 0.0, (np.zeros((2, 0)), np.zeros((2, 0)))
    if isinstance(estimator, FilteredEstimator):  # its two stages as reset left them
        alpha, stages = estimator.alpha, estimator.stages()
    order, feedforward, mu2, min_speed, gain = 0, False, 0.0, 0.0, 0.0
    lam, p_max, p0, qdt, rvar, at_rest = 1.0, 0.0, 0.0, 0.0, 0.0, False
    hessian2, p_hessian = 0.0, 0.0
    state = (np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))
    hessian_state = (np.zeros((m, 0)), np.zeros(0), np.zeros((0, 0), dtype=np.int64))
    if isinstance(inner, ZeroingEstimator):
        order, feedforward = inner.order, inner.feedforward
        mu2, min_speed = inner.mu2, inner.min_speed
    elif isinstance(inner, BroydenEstimator):
        gain, min_speed = inner.gain, inner.min_speed
    elif isinstance(inner, RLSEstimator):  # its P as reset left it: p0 I
        lam, p_max, p0, min_speed = inner.forgetting, inner.p_max, inner.p0, inner.min_speed
        state = (inner.P.copy(), np.zeros((n, n)), np.zeros(n))
    elif isinstance(inner, KalmanEstimator):  # the same; its update has no P2
        p_max, p0, min_speed = inner.p_max, inner.p0, inner.min_speed
        qdt, rvar, at_rest = inner.q * inner.dt, inner.r, inner.noise_at_rest
        state = (inner.P.copy(), np.zeros((0, 0)), np.zeros(n))
        if inner.hessian > 0:  # Σ (s, s) and its scratch A, Σg; Hp, g, the packed index
            hessian2, p_hessian = inner.hessian**2, inner.p_hessian
            sigma, hp, g, sg, a = inner.hessian_state()
            state, hessian_state = (sigma, a, sg), (hp, g, inner.packed_index.copy())
    fused = inner if isinstance(inner, FusedEstimator) else None
    model = inner.model if isinstance(inner, ModelJacobian) else None
    secant = _SECANT.get(type(inner), SECANT_NONE)
    if secant == SECANT_KALMAN and hessian2 > 0.0:
        secant = SECANT_KALMAN_HESSIAN
    if model is not None:
        secant = SECANT_MODEL
    return EstimatorArguments(
        fused, alpha, stages, order, feedforward, mu2, min_speed, gain, secant, lam, p_max,
        p0, qdt, rvar, at_rest, hessian2, p_hessian, (*state, *hessian_state), model,
    )  # fmt: skip
