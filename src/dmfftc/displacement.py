"""Commanded vs measured joint displacement over sliding windows: locks and effectiveness.

A joint that executes a fraction ``ρ`` of its command obeys ``θ_k = c + ρ p_k`` with
``p_k = φ Σ_{i<k} u_i`` the integral of the commands actually sent [rad]. Over a
window of the last ``2B + G`` samples made of a *reference* block (the oldest ``B``
samples), a gap of ``G`` samples and an *end* block (the newest ``B`` samples), the
block means give

    D = p̄_end − p̄_ref  (commanded displacement),   M = θ̄_end − θ̄_ref  (measured),

and ``ρ̂ = M / D`` with standard deviation ``s / |D|``, ``s = σθ √(2/B)`` for white
encoder noise σθ [rad] (two independent block means of B samples). ``B = 1, G = 0``
is the one-step comparison of a single gap.

* **Lock** (:func:`displacement_scan`): some window with ``|D| ≥ min_step`` has
  ``ρ̂ + conf · s/|D| ≤ ratio`` (any effectiveness ≥ ``ratio`` rejected at ``conf``
  standard deviations) *and* a shortfall ``(b − ρ̂)|D| ≥ sigmas · s`` from the believed
  effectiveness ``b`` (1 when healthy); for a joint believed degraded the command must
  not reverse inside the window. Without noise (``s = 0``) this is the one-step test:
  a commanded step that did not happen.
* **Effectiveness**: the shortest (most recent) window whose ``ρ̂`` has a standard
  deviation ≤ ``std_target`` (else the one with the largest ``|D| / s``) gives ``ρ̂`` and
  its standard deviation (what :class:`dmfftc.detector.FaultDetector` uses for degraded
  and recovered verdicts under noise).

Physical bound (docs/observer.md, :func:`lock_bound`): a lock at ``t0`` cannot be told
from noise before the commanded path since ``t0`` has a centred energy
``‖p − p̄‖₂ ≥ K σθ`` over some window, ``K = max(sigmas, conf / ratio)`` (15 with the
defaults 6, 3, 0.2). For two samples that is a commanded displacement of ``√2 K σθ``
(21 σθ); for a joint at constant speed v it takes ``N ≈ (12 K² σθ² / (vφ)²)^(1/3)``
samples. The block test with ``B = G = N/3`` reaches 94 % of that matched-filter
signal-to-noise ratio.

Windows never reach back past a joint's last restart (:meth:`DisplacementTest.restart`,
called at every change of the detector's belief), so a window never mixes two
conditions of the joint the detector already knows apart. The per-step scan is a numba
kernel (hand-written, as every compiled kernel of dmfftc); :class:`DisplacementTest` and
the compiled loop run :func:`~dmfftc.displacement_prune.displacement_scan_pruned`, which
gives :func:`displacement_scan`'s outputs bit for bit without evaluating the windows that
provably cannot pass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from dmfftc.displacement_prune import (
    MONOTONE,
    displacement_scan_pruned,
    prune_state,
    window_order,
)
from dmfftc.errors import ConfigError

__all__ = ["DisplacementTest", "displacement_scan", "lock_bound", "window_sizes"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def window_sizes(span: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Block lengths ``B`` and gaps ``G`` [samples] scanned, with ``2B + G ≤ span``.

    Roughly geometric (ratio ≤ 1.5) so that some window starts within a third of the
    age of a lock; ``B = 1, G = 0`` (one gap) is always included.
    """
    grid = [0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768]
    bs, gs = [], []
    for b in (g for g in grid if g >= 1):
        for g in grid:
            if 2 * b + g <= span:
                bs.append(b)
                gs.append(g)
    return np.array(bs, dtype=np.int64), np.array(gs, dtype=np.int64)


@njit(cache=True)
def displacement_scan(  # type: ignore[no-untyped-def]
    CE,
    CP,
    CQ,
    k,
    first,
    Bs,
    Gs,
    sigma,
    sigmas,
    ratio,
    conf,
    belief,
    min_step,
    min_speed,
    std_target,
    lock,
    rho,
    rho_std,
):
    """Scan all windows ending at sample ``k`` (docs in the module docstring), in place.

    Args:
        CE, CP: (H, n) rings of exclusive prefix sums of the residual ``e = θ − p`` and of
            ``p`` [rad·samples]: row ``j % H`` holds ``Σ_{i<j}``; rows up to ``k + 1`` set.
        CQ: the same for the commanded path length ``q = φ Σ |u|`` [rad·samples]. A
            window whose command reverses (``|D| < MONOTONE (q̄_end − q̄_ref)``) could give
            any ratio across a change of the joint's condition: it is not used for the
            ratio estimate, nor for the lock test of a joint believed degraded (a
            healthy joint that locks is locked whatever the window straddles).
        k: index of the newest sample.
        first: (n,) first sample index a window may use per joint.
        Bs, Gs: block lengths and gaps [samples] (:func:`window_sizes`).
        sigma: encoder noise σθ [rad]; sigmas: rejection level of the lock test [-].
        ratio: largest ``ρ̂`` that counts as locked; conf: ``ρ̂ + conf·std(ρ̂) ≤ ratio``
            is required (a joint at ``ratio`` or more is rejected at ``conf`` std).
        belief: (n,) the effectiveness the detector believes [-] (1 healthy): the
            shortfall is measured from ``belief · D``.
        min_step: smallest ``|D|`` tested [rad].
        min_speed: smallest mean commanded speed ``|D| / ((B + G) φ)`` tested [rad/sample].
        std_target: the ratio is taken from the shortest (most recent) window whose
            ``std(ρ̂) ≤ std_target``, else from the most informative one.
        lock: (n,) out: some window says locked.
        rho, rho_std: (n,) out: ``ρ̂`` and its standard deviation (NaN, inf when no
            window has ``|D| ≥ min_step``).
    """
    H = CE.shape[0]
    n = CE.shape[1]
    kp = (k + 1) % H
    best = np.full(n, -1.0)
    span = np.full(n, 1 << 62, dtype=np.int64)
    for i in range(n):
        lock[i] = False
        rho[i] = math.nan
        rho_std[i] = math.inf
    # windows outer, joints inner: the ring indices once per window; each joint still sees
    # the windows in the order of Bs, Gs (the same choices as a loop over joints first)
    for w in range(Bs.shape[0]):
        B = Bs[w]
        G = Gs[w]
        a = k + 1 - 2 * B - G  # first sample of the reference block
        if a < k + 2 - H or a < 0:
            continue
        e0 = (k + 1 - B) % H
        r1 = (a + B) % H
        a0 = a % H
        s = sigma * math.sqrt(2.0 / B)
        for i in range(n):
            if a < first[i]:
                continue
            D = (CP[kp, i] - CP[e0, i] - CP[r1, i] + CP[a0, i]) / B
            aD = abs(D)
            if aD < min_step or aD < min_speed * (B + G):
                continue
            path = (CQ[kp, i] - CQ[e0, i] - CQ[r1, i] + CQ[a0, i]) / B
            monotone = aD >= MONOTONE * path
            r = (CE[kp, i] - CE[e0, i] - CE[r1, i] + CE[a0, i]) / B  # M − D
            q = 1.0 + r / D
            if (
                (monotone or belief[i] >= 1.0)
                and q + conf * s / aD <= ratio
                and (belief[i] - q) * aD >= sigmas * s
            ):
                lock[i] = True
            if not monotone:
                continue
            sd = s / aD
            if sd <= std_target:  # good enough: keep the most recent such window
                if span[i] > 2 * B + G:
                    span[i] = 2 * B + G
                    rho[i] = q
                    rho_std[i] = sd
            elif span[i] == 1 << 62:
                info = aD / s if s > 0 else aD * 1e300
                if info > best[i]:
                    best[i] = info
                    rho[i] = q
                    rho_std[i] = sd


class DisplacementTest:
    """Sliding-window displacement test of all joints (module docstring).

    Args:
        n_joints: n.
        dt: sampling gap φ [s].
        noise_std: encoder noise σθ [rad] (declared, or estimated).
        window: longest window span [s]: a joint commanded slower than about
            ``sigmas·σθ/window`` cannot be tested (default 0.5 s).
        sigmas: rejection level of the believed effectiveness, in standard deviations.
        ratio: the largest measured/commanded ratio that counts as locked (< 0.5).
        conf: confidence of ``ratio ≤ ratio`` in standard deviations.
        min_step: smallest commanded displacement tested [rad] (default ``1e-9``).
        min_speed: smallest mean commanded speed tested [rad/s] (default ``1e-4``; the
            observer's excitation gate without noise, so that both see the same joints).
        std_target: ``rho`` comes from the most recent window whose ratio has at most
            this standard deviation (else from the most informative window).
    """

    def __init__(
        self,
        n_joints: int,
        dt: float,
        noise_std: float,
        *,
        window: float = 0.5,
        sigmas: float = 6.0,
        ratio: float = 0.2,
        conf: float = 3.0,
        min_step: float = 1e-9,
        min_speed: float = 1e-4,
        std_target: float = 0.03,
    ) -> None:
        for name, v in (("dt", dt), ("window", window), ("sigmas", sigmas), ("ratio", ratio)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"detector.{name} must be a finite number > 0, got {v!r}")
        if ratio >= 0.5:
            raise ConfigError(f"detector.fast_ratio must be < 0.5, got {ratio}")
        if not (math.isfinite(noise_std) and noise_std >= 0):
            raise ConfigError(f"observer.noise_std must be >= 0 [rad], got {noise_std!r}")
        self.n = int(n_joints)
        self.dt = float(dt)
        self.noise_std = float(noise_std)
        self.sigmas = float(sigmas)
        self.ratio = float(ratio)
        self.conf = float(conf)
        self.belief = np.ones(self.n)
        self.min_step = float(min_step)
        self.min_speed = float(min_speed)
        self.std_target = float(std_target)
        self.span = max(2, round(window / dt))
        self.window = self.span * self.dt
        self._Bs, self._Gs = window_sizes(self.span)
        self._order, self._after = window_order(self._Bs, self._Gs)
        H = self.span + 2
        self._FV, self._DQ, self._DQS = prune_state(H, self.n)
        self._CE = np.zeros((H, self.n))
        self._CP = np.zeros((H, self.n))
        self._CQ = np.zeros((H, self.n))
        self._q = np.zeros(self.n)
        self._first = np.zeros(self.n, dtype=np.int64)
        self._p = np.zeros(self.n)
        self._theta0 = np.zeros(self.n)
        self._k = -1
        self.lock = np.zeros(self.n, dtype=bool)
        self.rho = np.full(self.n, math.nan)
        self.rho_std = np.full(self.n, math.inf)

    def reset(self, theta0: ArrayLike) -> None:
        """Start from the measured angles ``theta0`` [rad] (sample 0)."""
        self._theta0 = np.array(theta0, dtype=float)
        self._p[:] = 0.0
        self._q[:] = 0.0
        self._CE[:] = 0.0
        self._CP[:] = 0.0
        self._CQ[:] = 0.0
        self._first[:] = 0
        self._DQS[:] = 0
        self._k = 0
        self._push(self._theta0)

    def restart(self, i: int) -> None:
        """Windows of joint ``i`` (0-based) start at the newest sample from now on."""
        self._first[i] = max(self._k, 0)

    def _push(self, theta: FloatArray) -> None:
        H = self._CE.shape[0]
        j, jn = self._k % H, (self._k + 1) % H
        self._CE[jn] = self._CE[j] + (theta - self._theta0 - self._p)
        self._CP[jn] = self._CP[j] + self._p
        self._CQ[jn] = self._CQ[j] + self._q

    def update(self, theta: ArrayLike, command: ArrayLike) -> BoolArray:
        """Take the sample after a gap commanded ``command`` [rad/s]; return the lock flags.

        ``rho`` and ``rho_std`` then hold each joint's ratio estimate and its standard
        deviation. A non-finite sample restarts every window.
        """
        th = np.asarray(theta, dtype=float)
        cmd = self.dt * np.asarray(command, dtype=float)
        self._p += cmd
        self._q += np.abs(cmd)
        if self._k < 0:
            self.reset(th)
        elif not np.isfinite(th).all():
            self._k += 1
            self._first[:] = self._k + 1
            H = self._CE.shape[0]
            self._CE[(self._k + 1) % H] = self._CE[self._k % H]
            self._CP[(self._k + 1) % H] = self._CP[self._k % H]
            self._CQ[(self._k + 1) % H] = self._CQ[self._k % H]
            self.lock[:] = False
            self.rho[:] = math.nan
            self.rho_std[:] = math.inf
            return self.lock
        else:
            self._k += 1
            self._push(th)
        displacement_scan_pruned(  # displacement_scan's outputs for less work
            self._CE,
            self._CP,
            self._CQ,
            self._k,
            self._first,
            self._Bs,
            self._Gs,
            self.noise_std,
            self.sigmas,
            self.ratio,
            self.conf,
            self.belief,
            self.min_step,
            self.min_speed * self.dt,
            self.std_target,
            self._order,
            self._after,
            self._FV,
            self._DQ,
            self._DQS,
            self.lock,
            self.rho,
            self.rho_std,
        )
        return self.lock


def lock_bound(
    command: ArrayLike,
    dt: float,
    noise_std: float,
    sigmas: float = 6.0,
    window: float = 0.5,
    min_step: float = 1e-7,
    ratio: float = 0.2,
    conf: float = 3.0,
) -> float:
    """Earliest detection delay [s] the physics allows for a lock at the first gap.

    ``command`` [rad/s] are the commands sent to the joint over the gaps after the
    onset; ``p_i = φ Σ_{j<i} u_j`` is where the joint should be at sample ``i`` (``p_0 = 0``
    at the onset), and a locked joint stays at ``p_0``. Telling the two apart from
    samples ``a … k`` with white noise σθ is a matched-filter problem whose
    signal-to-noise ratio is the centred energy ``‖p_{a..k} − p̄‖₂ / σθ``. The bound is
    the first sample ``k`` (the measurement that ends gap ``k − 1``) at which some window
    of at most ``window`` seconds reaches ``K = max(sigmas, conf / ratio)`` (15 with the
    defaults): below it no test rejects "healthy" at ``sigmas`` and "moves by at least
    ``ratio`` of its command" at ``conf`` standard deviations. For two samples the
    energy is ``|D|/√2``: the commanded displacement must exceed ``√2 K σθ`` (21 σθ).
    Without noise it is the first sample with ``|D| ≥ min_step``. ``inf`` if never.
    """
    u = np.asarray(command, dtype=float)
    K = max(sigmas, conf / ratio)
    span = max(2, round(window / dt))
    p = np.concatenate(([0.0], np.cumsum(dt * u)))
    s1 = np.concatenate(([0.0], np.cumsum(p)))
    s2 = np.concatenate(([0.0], np.cumsum(p * p)))
    for k in range(1, len(p)):
        if noise_std == 0.0:
            if np.abs(p[k] - p[max(0, k - span) : k]).max() >= min_step:
                return k * dt
            continue
        a = np.arange(max(0, k - span), k)  # windows a..k
        m = k + 1 - a
        S1 = s1[k + 1] - s1[a]
        energy = s2[k + 1] - s2[a] - S1 * S1 / m
        if energy.max() >= (K * noise_std) ** 2:
            return k * dt
    return math.inf
