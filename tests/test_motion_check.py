"""The health check of Eq. (H1): an estimate whose prediction of the measured motion fails."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from dmfftc.errors import MeasurementError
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


def _logged_run(seed: int, K: int, rate_every: int, latency: int, bad_from: int, rejected: float):
    """A logged run for :meth:`MotionCheck.replay`: a camera every ``rate_every`` samples,
    ``latency`` samples late, an estimate that turns wrong at sample ``bad_from`` (if ≥ 0),
    and a share ``rejected`` of the samples refused by the gate."""
    rng = np.random.default_rng(seed)
    dt = 1e-3
    t = np.arange(K) * dt + 0.25  # the sensors' clock (babbling before)
    theta = np.cumsum(1e-3 * np.array([1.0, -0.5, 0.7]) + 1e-4 * rng.normal(size=(K, 3)), axis=0)
    frame = np.maximum((np.arange(K) - latency) // rate_every * rate_every, 0)
    r = theta[frame] @ J_TRUE.T + 1e-5 * rng.normal(size=(K, 3))
    pt = t[frame] if rate_every > 1 or latency > 0 else np.full(K, np.nan)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    J = np.repeat(J_TRUE[None], K, axis=0) + 1e-3 * rng.normal(size=(K, 3, 3))
    if bad_from >= 0:
        J[bad_from:] = rot @ J[bad_from:]
    accepted = rng.random(K) >= rejected
    return accepted, t, pt, theta, r, J


@pytest.mark.parametrize(
    ("seed", "rate_every", "latency", "bad_from", "rejected"),
    [
        (0, 1, 0, 600, 0.0),  # every sample a frame, no stamps: the ideal sensors' case
        (1, 1, 0, -1, 0.0),  # a right estimate: no flag
        (2, 10, 0, 900, 0.05),  # a 100 Hz camera, some samples refused
        (3, 33, 30, 400, 0.0),  # a 30 Hz camera 30 ms late: stamps repeat
        (4, 10, 20, 1500, 0.2),
    ],
)
def test_replay_flags_where_update_would_with_the_same_z(
    seed: int, rate_every: int, latency: int, bad_from: int, rejected: float
) -> None:
    """The fast engine's motion check (compiled, over a logged run) is MotionCheck.update's."""
    K = 4000
    accepted, t, pt, theta, r, J = _logged_run(seed, K, rate_every, latency, bad_from, rejected)
    ref = MotionCheck(1e-3, position_noise=1e-5, joint_noise=0.0)
    want, z_want = -1, float("nan")
    for k in range(K):
        if accepted[k] and ref.update(
            t[k], theta[k], r[k], None if np.isnan(pt[k]) else float(pt[k]), J[k]
        ):
            want, z_want = k, ref.z
            break
    fresh = MotionCheck(1e-3, position_noise=1e-5, joint_noise=0.0)
    k, z = fresh.replay(accepted, t, pt, theta, r, J)
    assert k == want
    assert (bad_from >= 0) == (k >= 0)  # the wrong estimates are flagged, the right one not
    if k >= 0:
        assert z == z_want  # the same arithmetic in the same order: equal, not close
        assert z > MOTION_LIMIT
    assert fresh.flagged_s is None  # the replay leaves the check's own state alone


def test_replay_refuses_arrays_that_disagree() -> None:
    accepted, t, pt, theta, r, J = _logged_run(0, 100, 1, 0, -1, 0.0)
    check = MotionCheck(1e-3, position_noise=1e-5, joint_noise=0.0)
    with pytest.raises(MeasurementError, match=r"theta \(K, n\)"):
        check.replay(accepted, t, pt, theta[:-1], r, J)
    with pytest.raises(MeasurementError, match="MotionCheck.replay"):
        check.replay(accepted, t, pt, theta, r, J[:, :2])
