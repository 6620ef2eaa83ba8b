"""The health check of Eq. (H1): an estimate whose prediction of the measured motion fails."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from dmfftc.runtime.health import MOTION_LIMIT, MOTION_PERSIST, MotionCheck
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate

J_TRUE = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3], [0.1, 0.0, 1.0]])


def _feed(
    check: MotionCheck, J_est: np.ndarray, sigma: float, steps: int = 2000, speed: float = 1.0
) -> bool:
    """A linear arm r = J_TRUE θ moving ``speed``·1e-3 rad per step, sampled with noise σ [m]."""
    rng = np.random.default_rng(0)
    theta = np.zeros(3)
    flagged = False
    for k in range(steps):
        theta = theta + speed * 1e-3 * np.array([1.0, -0.5, 0.7])
        r = J_TRUE @ theta + sigma * rng.normal(size=3)
        flagged |= check.update(k * 1e-3, theta, r, None, J_est)
    return flagged


def test_right_estimate_on_declared_noise_is_not_flagged() -> None:
    check = MotionCheck(1e-3, position_noise=1e-4, joint_noise=0.0)
    assert not _feed(check, J_TRUE, 1e-4)
    assert check.z < 2.0  # about 1 when the declared noise is what is measured


def test_wrong_estimate_is_flagged() -> None:
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    check = MotionCheck(1e-3, position_noise=1e-6, joint_noise=0.0)
    assert _feed(check, rot @ J_TRUE, 1e-6)  # 90° off in two axes
    assert check.z > MOTION_LIMIT
    assert check.flagged_s is not None
    assert check.flagged_s >= check.window_s + MOTION_PERSIST - 1e-9  # window, then persistence


def test_noise_far_above_the_declared_is_flagged() -> None:
    # slow motion (1 µrad per step): the camera noise, 100× the declared, dominates
    check = MotionCheck(1e-3, position_noise=1e-5, joint_noise=0.0)
    assert _feed(check, J_TRUE, 1e-3, speed=1e-3)
    ok = MotionCheck(1e-3, position_noise=1e-3, joint_noise=0.0)
    assert not _feed(ok, J_TRUE, 1e-3, speed=1e-3)


def _run(kind: str) -> object:
    cfg = get_scenario("paper-B").with_overrides(duration=3.0, position_noise=1e-5)
    est = dataclasses.replace(cfg.estimator, kind=kind, params={})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(dataclasses.replace(cfg, estimator=est))


def test_hopeless_estimator_setting_is_flagged_and_the_default_is_not() -> None:
    good = _run("fused")
    assert good.status == "ok", good.reason  # type: ignore[attr-defined]
    assert not any("predicts" in w for w in good.warnings)  # type: ignore[attr-defined]
    bad = _run("ds1")  # differences 10 µm camera noise twice: Ĵ is garbage
    assert bad.status == "tracking_lost"  # type: ignore[attr-defined]
    text = "no longer predicts the measured motion"
    assert any(text in w for w in bad.warnings)  # type: ignore[attr-defined]


def test_one_frames_terms_equal_numpys_reading_of_eq_h1():
    """The compiled terms of a frame against numpy's evaluation of the same formula (1e-12
    relative: only the order of the sums differs), and an overflowing Ĵ gives inf."""
    from dmfftc.runtime.health import MOTION_FLOOR, MOTION_REL
    from dmfftc.runtime.motion_kernel import motion_terms

    rng = np.random.default_rng(4)
    for m, n in ((3, 6), (3, 7), (2, 4)):
        J0 = rng.normal(size=(m, n))
        th, th0 = rng.normal(size=n), rng.normal(size=n)
        r, r0 = rng.normal(size=m), rng.normal(size=m)
        r2, t2 = 1e-8, 4e-8
        pred = J0 @ (th - th0)
        eps = (r - r0) - pred
        den = 2 * m * r2 + 2 * t2 * np.sum(J0 * J0) + MOTION_REL**2 * pred @ pred
        num, got = motion_terms(J0, th, th0, r, r0, r2, t2, MOTION_REL**2, MOTION_FLOOR**2)
        assert num == pytest.approx(eps @ eps, rel=1e-12)
        assert got == pytest.approx(den + MOTION_FLOOR**2, rel=1e-12)
    big = np.full((3, 6), 1e200)
    num, _ = motion_terms(big, np.ones(6), np.zeros(6), np.zeros(3), np.zeros(3), 0.0, 0.0, 0.09,
                          1e-18)  # fmt: skip
    assert num == np.inf


def test_shapes_that_disagree_are_refused_before_the_kernel() -> None:
    """The frames' terms run in a kernel without bounds checks: a bad shape must not reach it."""
    from dmfftc.errors import MeasurementError

    check = MotionCheck(1e-3, position_noise=1e-4, joint_noise=0.0)
    J = np.ones((3, 4))
    with pytest.raises(MeasurementError, match=r"J \(m, n\)"):
        check.update(0.0, np.zeros(5), np.zeros(3), None, J)  # n = 5 against J's 4
    with pytest.raises(MeasurementError, match=r"J \(m, n\)"):
        check.update(0.0, np.zeros(4), np.zeros(2), None, J)  # m = 2 against J's 3
    check.update(0.0, np.zeros(4), np.zeros(3), None, J)
    check.update(0.1, np.arange(4), np.zeros(3), None, J)  # integers: taken as float64
    with pytest.raises(MeasurementError, match="keep its shape"):
        check.update(0.2, np.zeros(5), np.zeros(3), None, np.ones((3, 5)))
    with pytest.raises(MeasurementError, match=r"J \(m, n\)"):
        check.update(0.3, np.zeros(4), np.zeros(3), None, np.ones((3, 5)))
    assert check.update(0.4, np.zeros(4), np.zeros(3), None, J) is False  # still working
