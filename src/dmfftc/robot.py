"""Serial robots described by a standard Denavit–Hartenberg table.

The robot model lives here for the *plant* (the simulated robot) and for
evaluation (the true Jacobian in figures). The controller never reads it: it
only receives measurements (see :mod:`dmfftc.controller`).

Convention (standard DH): for joint ``i`` with coordinate ``q_i``,

.. math::

    \\theta_i = s_i q_i + o_i, \\qquad
    A_i = R_z(\\theta_i)\\, T_z(d_i)\\, T_x(a_i)\\, R_x(\\alpha_i),

and the end-effector is the origin of the last frame, ``f(q) = (A_1 \\cdots A_n)[:3, 3]``
(Eq. (1) of the paper, ``f(θ) = r_e``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
import numpy.typing as npt
from numba import njit

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.kernel_options import LEAF

FloatArray = npt.NDArray[np.float64]
DHArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

__all__ = [
    "ROBOTS",
    "DHRobot",
    "available_robots",
    "dh_position",
    "dh_position_jacobian",
    "iiwa14",
    "jaco2",
    "make_robot",
    "random_dh_robot",
]


# The DH kernels stay hand-written on purpose (issue 12): they run inside compiled (numba)
# loops, at every control step, where no Python library can be called.
@njit(cache=True)
def dh_frames(
    q: FloatArray,
    a: FloatArray,
    twist: FloatArray,
    d: FloatArray,
    offset: FloatArray,
    sign: FloatArray,
    frames: FloatArray,
) -> None:
    """Fill ``frames[i]`` (4×4) with ``A_1 ⋯ A_{i}``; ``frames[0]`` is the base.

    Args:
        q: joint coordinates [rad], shape (n,).
        a, d, offset, sign: DH table, shape (n,) each ([m], [m], [rad], [-]).
        twist: ``[cos α_i; sin α_i]``, shape (2, n) (the link twists' trig, precomputed).
        frames: output, shape (n + 1, 4, 4).
    """
    n = q.shape[0]
    for r in range(4):
        for c in range(4):
            frames[0, r, c] = 1.0 if r == c else 0.0
    for i in range(n):
        th = sign[i] * q[i] + offset[i]
        ct = math.cos(th)
        st = math.sin(th)
        ca = twist[0, i]
        sa = twist[1, i]
        # A_i = [[ct, -st ca,  st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d], [0,0,0,1]]
        for r in range(3):
            p0 = frames[i, r, 0]
            p1 = frames[i, r, 1]
            p2 = frames[i, r, 2]
            frames[i + 1, r, 0] = p0 * ct + p1 * st
            frames[i + 1, r, 1] = -p0 * st * ca + p1 * ct * ca + p2 * sa
            frames[i + 1, r, 2] = p0 * st * sa - p1 * ct * sa + p2 * ca
            frames[i + 1, r, 3] = p0 * a[i] * ct + p1 * a[i] * st + p2 * d[i] + frames[i, r, 3]
        frames[i + 1, 3, 0] = 0.0
        frames[i + 1, 3, 1] = 0.0
        frames[i + 1, 3, 2] = 0.0
        frames[i + 1, 3, 3] = 1.0


@njit(**LEAF)
def dh_position(
    q: FloatArray,
    a: FloatArray,
    twist: FloatArray,
    d: FloatArray,
    offset: FloatArray,
    sign: FloatArray,
    out: FloatArray,
) -> None:
    """End-effector position ``r_e = f(q)`` [m] (Eq. (1)), written into ``out`` (3,).

    Only the rotation needed for the next frame is carried (none after the last joint); no
    4×4 products.
    """
    n = q.shape[0]
    # rotation R (3x3) and position p of the current frame
    R00, R01, R02 = 1.0, 0.0, 0.0
    R10, R11, R12 = 0.0, 1.0, 0.0
    R20, R21, R22 = 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for i in range(n):
        th = sign[i] * q[i] + offset[i]
        ct = math.cos(th)
        st = math.sin(th)
        ca = twist[0, i]
        sa = twist[1, i]
        # translation of A_i in the current frame: (a ct, a st, d)
        tx = a[i] * ct
        ty = a[i] * st
        tz = d[i]
        px += R00 * tx + R01 * ty + R02 * tz
        py += R10 * tx + R11 * ty + R12 * tz
        pz += R20 * tx + R21 * ty + R22 * tz
        if i == n - 1:  # the last frame's rotation moves no position
            break
        # rotation of A_i: columns (ct, st, 0), (-st ca, ct ca, sa), (st sa, -ct sa, ca)
        n00 = R00 * ct + R01 * st
        n01 = -R00 * st * ca + R01 * ct * ca + R02 * sa
        n02 = R00 * st * sa - R01 * ct * sa + R02 * ca
        n10 = R10 * ct + R11 * st
        n11 = -R10 * st * ca + R11 * ct * ca + R12 * sa
        n12 = R10 * st * sa - R11 * ct * sa + R12 * ca
        n20 = R20 * ct + R21 * st
        n21 = -R20 * st * ca + R21 * ct * ca + R22 * sa
        n22 = R20 * st * sa - R21 * ct * sa + R22 * ca
        R00, R01, R02 = n00, n01, n02
        R10, R11, R12 = n10, n11, n12
        R20, R21, R22 = n20, n21, n22
    out[0] = px
    out[1] = py
    out[2] = pz


@njit(cache=True)
def dh_position_jacobian(
    q: FloatArray,
    a: FloatArray,
    twist: FloatArray,
    d: FloatArray,
    offset: FloatArray,
    sign: FloatArray,
    frames: FloatArray,
    out: FloatArray,
) -> None:
    """Geometric position Jacobian ``J = ∂f/∂q`` (3×n) of Eq. (2), into ``out``.

    Column i is ``s_i z_{i-1} × (p_n − p_{i-1})`` (revolute joints), with
    ``z_{i-1}``, ``p_{i-1}`` the axis and origin of frame i−1 and ``s_i`` the joint sign.
    """
    n = q.shape[0]
    dh_frames(q, a, twist, d, offset, sign, frames)
    ex = frames[n, 0, 3]
    ey = frames[n, 1, 3]
    ez = frames[n, 2, 3]
    for i in range(n):
        zx = frames[i, 0, 2]
        zy = frames[i, 1, 2]
        zz = frames[i, 2, 2]
        dx = ex - frames[i, 0, 3]
        dy = ey - frames[i, 1, 3]
        dz = ez - frames[i, 2, 3]
        out[0, i] = sign[i] * (zy * dz - zz * dy)
        out[1, i] = sign[i] * (zz * dx - zx * dz)
        out[2, i] = sign[i] * (zx * dy - zy * dx)


def _tuple(
    values: Sequence[float] | np.ndarray, field_name: str, n: int | None
) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ConfigError(f"{field_name} must be a list of numbers, got {values!r}") from None
    if n is not None and len(out) != n:
        raise ConfigError(f"{field_name} must have {n} entries (one per joint), got {len(out)}")
    return out


@dataclass(frozen=True)
class DHRobot:
    """A serial revolute-joint robot from a standard DH table (frozen, validated).

    Args:
        name: label used in reports.
        a: link lengths ``a_i`` [m].
        alpha: link twists ``α_i`` [rad].
        d: link offsets ``d_i`` [m].
        offset: joint offsets ``o_i`` [rad] (``θ_i = s_i q_i + o_i``); default zeros.
        sign: joint signs ``s_i`` (±1); default ones.
        lower: joint-angle lower limits ``θ⁻`` [rad] (``-inf`` for a continuous joint).
        upper: joint-angle upper limits ``θ⁺`` [rad].
        velocity_limit: joint-speed limits ``θ̇⁺ = −θ̇⁻`` [rad/s] (``inf`` for none).
    """

    name: str
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    d: tuple[float, ...]
    offset: tuple[float, ...] = ()
    sign: tuple[float, ...] = ()
    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    velocity_limit: tuple[float, ...] = ()
    _arrays: DHArrays = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.a)
        if n < 1:
            raise ConfigError("robot.a must list at least one joint")
        fix = object.__setattr__
        fix(self, "a", _tuple(self.a, "robot.a", n))
        fix(self, "alpha", _tuple(self.alpha, "robot.alpha", n))
        fix(self, "d", _tuple(self.d, "robot.d", n))
        fix(self, "offset", _tuple(self.offset or (0.0,) * n, "robot.offset", n))
        fix(self, "sign", _tuple(self.sign or (1.0,) * n, "robot.sign", n))
        fix(self, "lower", _tuple(self.lower or (-math.inf,) * n, "robot.lower", n))
        fix(self, "upper", _tuple(self.upper or (math.inf,) * n, "robot.upper", n))
        fix(
            self,
            "velocity_limit",
            _tuple(self.velocity_limit or (math.inf,) * n, "robot.velocity_limit", n),
        )
        for name in ("a", "alpha", "d", "offset"):
            vals = getattr(self, name)
            if not all(math.isfinite(v) for v in vals):
                raise ConfigError(f"robot.{name} must be finite numbers, got {list(vals)}")
        if not all(s in (1.0, -1.0) for s in self.sign):
            raise ConfigError(f"robot.sign entries must be +1 or -1, got {list(self.sign)}")
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if math.isnan(lo) or math.isnan(hi) or not lo < hi:
                raise ConfigError(
                    f"robot.lower/upper of joint {i + 1} must satisfy lower < upper, "
                    f"got [{lo}, {hi}]"
                )
        if not all(v > 0 and not math.isnan(v) for v in self.velocity_limit):
            raise ConfigError(
                f"robot.velocity_limit entries must be > 0 [rad/s] (inf for none), "
                f"got {list(self.velocity_limit)}"
            )
        arrays: DHArrays = (
            np.array(self.a),
            np.array([np.cos(self.alpha), np.sin(self.alpha)]),
            np.array(self.d),
            np.array(self.offset),
            np.array(self.sign),
        )
        fix(self, "_arrays", arrays)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.a)

    @property
    def dh_arrays(self) -> DHArrays:
        """``(a, [cos α; sin α], d, offset, sign)`` as float arrays (for compiled kernels)."""
        return self._arrays

    def _q(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.n,):
            raise ConfigError(f"joint vector must have shape ({self.n},), got {arr.shape}")
        return arr

    def position(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """End-effector position ``f(q)`` [m], Eq. (1)."""
        out = np.empty(3)
        dh_position(self._q(q), *self._arrays, out)
        return out

    def frames(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """All frames ``A_1⋯A_i`` for i = 0..n, shape (n + 1, 4, 4)."""
        out = np.empty((self.n + 1, 4, 4))
        dh_frames(self._q(q), *self._arrays, out)
        return out

    def jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Position Jacobian ``J(q) = ∂f/∂q`` (3×n) [m/rad], Eq. (2)."""
        out = np.empty((3, self.n))
        frames = np.empty((self.n + 1, 4, 4))
        dh_position_jacobian(self._q(q), *self._arrays, frames, out)
        return out

    def joint_positions(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Origins of frames 0..n [m], shape (n + 1, 3): the polyline drawn in arm pictures."""
        return self.frames(q)[:, :3, 3].copy()

    def with_changes(self, **changes: object) -> DHRobot:
        """A copy with some fields replaced (e.g. a biased model for a model-based baseline)."""
        from dataclasses import replace

        return replace(self, **changes)  # type: ignore[arg-type]


def jaco2() -> DHRobot:
    """Kinova Jaco2 (6 joints, 60° wrist, pen hand): the paper's table (see docs/paper.md).

    DH from Kinova's formulas with D1 = 0.2755, D2 = 0.41, D3 = 0.2073,
    D4 = D5 = 0.07433, D6 = 0.13, e2 = 0.0098, aa = 30°, k = sin(aa)/sin(2 aa); the
    paper quotes α4 = 1.047 and d6 = −0.1729. Speed limits are Kinova's datasheet
    values (36°/s for joints 1–3, 48°/s for joints 4–6). Joints 2 and 3 have
    physical ranges [47°, 313°] and [19°, 341°]; with Kinova's mapping (θ2 = Q2 − π/2,
    θ3 = Q3 + π/2) they are [−43°, 223°] and [109°, 431°] in these DH angles.
    Joints 1, 4, 5, 6 turn continuously.
    """
    aa = math.radians(30.0)
    k = math.sin(aa) / math.sin(2 * aa)
    D1, D2, D3, D4, D5, D6, e2 = 0.2755, 0.41, 0.2073, 0.07433, 0.07433, 0.13, 0.0098
    deg = math.radians
    inf = math.inf
    return DHRobot(
        name="jaco2",
        a=(0.0, D2, 0.0, 0.0, 0.0, 0.0),
        alpha=(math.pi / 2, math.pi, math.pi / 2, math.pi / 3, math.pi / 3, math.pi),
        d=(D1, 0.0, -e2, -(D3 + k * D4), -k * (D4 + D5), -(k * D5 + D6)),
        lower=(-inf, deg(47.0 - 90.0), deg(19.0 + 90.0), -inf, -inf, -inf),
        upper=(inf, deg(313.0 - 90.0), deg(341.0 + 90.0), inf, inf, inf),
        velocity_limit=(deg(36.0),) * 3 + (deg(48.0),) * 3,
    )


def iiwa14() -> DHRobot:
    """KUKA LBR iiwa 14 R820 (7 joints), standard DH from the published link lengths.

    d1 = 0.36, d3 = 0.42, d5 = 0.40, d7 = 0.126 m (flange), all a_i = 0, α alternating
    ∓π/2; joint ranges ±170°, ±120°, ±170°, ±120°, ±170°, ±120°, ±175°; speed limits
    85, 85, 100, 75, 130, 135, 135 °/s (KUKA datasheet).
    """
    deg = math.radians
    h = math.pi / 2
    rng = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
    return DHRobot(
        name="iiwa14",
        a=(0.0,) * 7,
        alpha=(-h, h, h, -h, -h, h, 0.0),
        d=(0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126),
        lower=tuple(-deg(v) for v in rng),
        upper=tuple(deg(v) for v in rng),
        velocity_limit=tuple(deg(v) for v in (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0)),
    )


def random_dh_robot(seed: int, n: int = 7, name: str | None = None) -> DHRobot:
    """A random (seeded) revolute DH robot of reasonable arm size, for model-free tests.

    Link lengths and offsets are drawn in [0.05, 0.35] m with random signs and
    twists in {±π/2} plus a random perturbation, so no structure is shared with
    any preset.
    """
    if n < 1:
        raise ConfigError(f"random robot: n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.05, 0.3, n) * rng.choice([0.0, 1.0], n, p=[0.4, 0.6])
    d = rng.uniform(0.05, 0.35, n) * rng.choice([-1.0, 1.0], n)
    alpha = rng.choice([-math.pi / 2, math.pi / 2], n) + rng.uniform(-0.3, 0.3, n)
    return DHRobot(
        name=name or f"random-{seed}",
        a=tuple(a),
        alpha=tuple(alpha),
        d=tuple(d),
        offset=tuple(rng.uniform(-math.pi, math.pi, n)),
    )


ROBOTS: Mapping[str, Callable[[], DHRobot]] = MappingProxyType({"jaco2": jaco2, "iiwa14": iiwa14})


def available_robots() -> list[str]:
    """Names of the robot presets."""
    return sorted(ROBOTS)


def make_robot(name: str) -> DHRobot:
    """A robot preset by name (``"jaco2"``, ...)."""
    try:
        return ROBOTS[name]()
    except KeyError:
        raise UnknownNameError(
            f"robot preset '{name}' is unknown; valid: {', '.join(available_robots())}"
        ) from None
