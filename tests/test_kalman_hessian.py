"""The Kalman estimator's Hessian state (Eqs. (K1h), (K2h)): a dense reference, a quadratic
map it follows without lag, rest, options."""

from __future__ import annotations

import numpy as np
import pytest

from dmfftc.errors import ConfigError
from dmfftc.estimator import KalmanEstimator, make_estimator
from dmfftc.estimator.kalman_hessian import packed_index

DT = 1e-3
M, N = 2, 3
RNG = np.random.default_rng(7)
A0 = RNG.normal(size=(M, N)) * 0.3
HS = RNG.normal(size=(M, N, N)) * 0.4
HS = 0.5 * (HS + HS.transpose(0, 2, 1))  # symmetric Hessians [m/rad²]


def f(theta: np.ndarray) -> np.ndarray:
    """A quadratic map: f_i = A0_i θ + ½ θᵀ H_i θ (so J(θ) = A0 + H θ exactly)."""
    return A0 @ theta + 0.5 * np.einsum("j,ijl,l->i", theta, HS, theta)


def jac(theta: np.ndarray) -> np.ndarray:
    return A0 + np.einsum("ijl,l->ij", HS, theta)


def path(k: int) -> np.ndarray:
    t = k * DT
    return 0.4 * np.array([np.sin(1.3 * t), np.sin(0.7 * t + 1.0), np.cos(0.9 * t)])


def dense_step(z, Sig, h, dr, q, r, p_max, hess, p_h):
    """The textbook filter on the stacked state vec(z) (m·s entries, no block structure).

    Measurement Δr = (I_m ⊗ gᵀ) z + v, then z ← (I_m ⊗ F) z, Σ ← FΣFᵀ scaled + Q
    (Eqs. (K1h), (K2h)), written with dense numpy matrices.
    """
    n = h.shape[0]
    idx = packed_index(n)
    nh = n * (n + 1) // 2
    s = n + nh
    g = np.zeros(s)
    g[:n] = h
    for j in range(n):
        for k in range(j, n):
            g[n + idx[j, k]] = (0.5 if j == k else 1.0) * h[j] * h[k]
    m = z.shape[0] // s
    C = np.kron(np.eye(m), g[None, :])
    S = C @ Sig @ C.T + r * np.eye(m)
    K = Sig @ C.T @ np.linalg.inv(S)
    z = z + K @ (dr - C @ z)
    Sig = Sig - K @ C @ Sig
    F = np.eye(s)
    for j in range(n):
        for k in range(n):
            F[j, n + idx[j, k]] += h[k]
    Fm = np.kron(np.eye(m), F)
    qh = hess**2 * np.linalg.norm(h)
    c = np.r_[np.full(n, np.sqrt(1 - q * DT / p_max)), np.full(nh, np.sqrt(1 - qh / p_h))]
    Dm = np.kron(np.eye(m), np.diag(c))
    Sig = Dm @ Fm @ Sig @ Fm.T @ Dm + np.kron(
        np.eye(m), np.diag(np.r_[np.full(n, q * DT), np.full(nh, qh)])
    )
    return Fm @ z, Sig


def test_block_filter_matches_the_dense_filter_on_vec_z():
    q, r, p0, p_max, hess, p_h = 1e-2, 2e-12, 1e-6, 1.0, 0.03, 0.1
    est = KalmanEstimator(DT, q=q, r=r, p0=p0, p_max=p_max, hessian=hess, p_hessian=p_h)
    th = path(0)
    J0 = jac(th) + 1e-3
    est.reset(J0, th, f(th))
    nh = N * (N + 1) // 2
    s = N + nh
    z = np.concatenate([np.r_[J0[i], np.zeros(nh)] for i in range(M)])
    Sig = np.kron(np.eye(M), np.diag(np.r_[np.full(N, p0), np.full(nh, p_h)]))
    prev = th
    for k in range(1, 40):
        th = path(k * 25)  # large steps, so the Hessian terms matter
        est.update(th, f(th))
        z, Sig = dense_step(z, Sig, th - prev, f(th) - f(prev), q, r, p_max, hess, p_h)
        prev = th
    zJ = np.array([z[i * s : i * s + N] for i in range(M)])
    zH = np.array([z[i * s + N : (i + 1) * s] for i in range(M)])
    idx = packed_index(N)
    assert np.allclose(est.J, zJ, rtol=0, atol=1e-10)
    assert np.allclose(est.H, zH[:, idx], rtol=0, atol=1e-8)
    assert np.allclose(est.P, Sig[:N, :N], rtol=1e-8, atol=1e-16)
    # the whole shared covariance: the H block and the J-H cross block too
    assert np.allclose(est._P, Sig[:s, :s], rtol=1e-8, atol=1e-16)
    # the rows never correlate and share one covariance (the block structure)
    assert np.abs(Sig[:s, s:]).max() == 0.0
    assert np.allclose(Sig[:s, :s], Sig[s:, s:], rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("q", [1e-3, 1e-2])
def test_follows_a_changing_jacobian_with_less_lag_than_the_random_walk(q):
    """On a quadratic map J(θ) changes along the path; the Hessian state predicts it.

    Mean relative error of Ĵ along the motion, Σ‖(Ĵ − J)Δθ‖ / Σ‖JΔθ‖ over 5–20 s (measured:
    2.1e-3 → 7e-5 at q = 1e-3, 8.6e-4 → 1.3e-4 at q = 1e-2); asserted: ≥ 4× smaller.
    """
    errs = {}
    for hess in (0.0, 0.03):
        est = KalmanEstimator(DT, q=q, hessian=hess)
        th = path(0)
        est.reset(jac(th), th, f(th))
        num = den = 0.0
        for k in range(1, 20001):  # 20 s at 1 kHz, ~0.3 rad/s
            th = path(k)
            est.update(th, f(th))
            if k > 5000:  # after the Hessian along the path is learnt
                v = path(k + 1) - th
                num += float(np.linalg.norm((est.J - jac(th)) @ v))
                den += float(np.linalg.norm(jac(th) @ v))
        errs[hess] = num / den
    assert errs[0.0] > 5e-4  # the random walk lags
    assert errs[0.03] < 0.25 * errs[0.0]


def test_at_rest_nothing_changes():
    th = path(0)
    a = KalmanEstimator(DT, q=1e-2, hessian=0.03)
    a.reset(jac(th), th, f(th))
    for k in range(1, 50):
        a.update(path(k), f(path(k)))
    J, P, H = a.J.copy(), a.P.copy(), a.H.copy()
    for _ in range(20):
        a.update(path(49) + 1e-10, f(path(49)))  # below the dead band: at rest
    assert np.array_equal(a.J, J) and np.array_equal(a.P, P) and np.array_equal(a.H, H)


def test_noise_at_rest_with_the_hessian_state_is_refused():
    """The Hessian state holds the whole filter at rest: asking for the time update there
    too is refused by name instead of being ignored."""
    with pytest.raises(ConfigError, match=r"estimator\.noise_at_rest .* estimator\.hessian"):
        KalmanEstimator(DT, hessian=0.03, noise_at_rest=True)
    KalmanEstimator(DT, noise_at_rest=True)  # without the Hessian state: the plain filter's


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"hessian": -1.0}, "estimator.hessian"),
        ({"hessian": 0.03, "p_hessian": 0.0}, "estimator.p_hessian"),
    ],
)
def test_options_are_checked(options, match):
    with pytest.raises(ConfigError, match=match):
        KalmanEstimator(DT, **options)


def test_scenario_params_reach_the_estimator():
    est = make_estimator("kalman", DT, hessian=0.03, p_hessian=0.05)
    assert isinstance(est, KalmanEstimator)
    assert est.hessian == 0.03 and est.p_hessian == 0.05
