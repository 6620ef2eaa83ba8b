"""Common interface of the velocity-level QP solvers and the KKT residual of Eq. (26).

Every solver answers QP2 of the paper, Eqs. (18)-(20)::

    minimize    ½ xᵀx
    subject to  C x = d,   lower ≤ x ≤ upper

with ``x`` the joint velocities (length ``n``), ``C = [J; A]`` of shape ``(p, n)`` (the task
Jacobian ``J`` and one unit row ``e_iᵀ`` per locked joint) and ``d = [ṙ_d + μ₁(r_d − r_e); 0]``.

Its primal–dual form, Eqs. (21)-(25), uses ``y = [x; u] ∈ R^{n+p}``,
``Q = [[I, −Cᵀ], [C, 0]]``, ``z = [0; −d]`` and the box ``Ω = {y⁻ ≤ y ≤ y⁺}`` with
``y⁻ = [lower; −∞]``, ``y⁺ = [upper; +∞]``. Since ``Qy + z = [x − Cᵀu; Cx − d]``, the error
of Eq. (26) is::

    e(y) = y − P_Ω(y − (Qy + z)) = [x − clip(Cᵀu, lower, upper); Cx − d]

and ``e(y) = 0`` (Eq. (24)) exactly when ``x = clip(Cᵀu)`` and ``Cx = d``, i.e. when ``(x, u)``
satisfies the KKT conditions of QP2. :func:`kkt_residual` returns ``‖e(y)‖₂``; every solver
reports it for the pair it returns, so that solvers can be compared on one scale.

The numerical kernels here (:func:`kkt_residual_kernel`, :func:`check_problem_kernel`) are
plain ``numba.njit`` functions on float64 arrays so that a whole control loop written in numba
can call them directly.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from dmfftc.errors import ConfigError
from dmfftc.kernel_options import LEAF

__all__ = [
    "PROBLEM_OK",
    "Solver",
    "as_arrays",
    "as_problem",
    "check_problem_kernel",
    "kkt_residual",
    "kkt_residual_kernel",
    "raise_for_problem_code",
]

FloatArray = NDArray[np.float64]

#: Return code of :func:`check_problem_kernel` for a well-formed problem.
PROBLEM_OK = 0
_PROBLEM_MESSAGES = {
    1: "C and d of the QP must be finite (found NaN or inf)",
    2: "QP bounds must not be NaN (use ±inf for an absent bound)",
    3: "QP bounds must satisfy lower ≤ upper, lower < +inf and upper > −inf",
}


@njit(**LEAF)
def check_problem_kernel(C: FloatArray, d: FloatArray, lower: FloatArray, upper: FloatArray) -> int:
    """Check the values of a QP2 instance (shapes are the caller's business).

    Args:
        C: Constraint matrix, shape ``(p, n)``.
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds, shape ``(n,)`` (``−inf`` allowed).
        upper: Upper bounds, shape ``(n,)`` (``+inf`` allowed).

    Returns:
        ``0`` if the problem is well formed, ``1`` if ``C`` or ``d`` is not finite, ``2`` if a
        bound is NaN, ``3`` if ``lower_i > upper_i``, ``lower_i = +inf`` or ``upper_i = −inf``.
    """
    p, n = C.shape
    for j in range(p):
        if not math.isfinite(d[j]):
            return 1
        for i in range(n):
            if not math.isfinite(C[j, i]):
                return 1
    for i in range(n):
        lo = lower[i]
        hi = upper[i]
        if math.isnan(lo) or math.isnan(hi):
            return 2
        if lo > hi or lo == math.inf or hi == -math.inf:
            return 3
    return 0


@njit(**LEAF)
def kkt_residual_kernel(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    x: FloatArray,
    u: FloatArray,
) -> float:
    """``‖e(y)‖₂`` of Eq. (26) at ``y = [x; u]``, without forming ``Q``.

    ``e(y) = [x − clip(Cᵀu, lower, upper); Cx − d]``.

    Args:
        C: Constraint matrix, shape ``(p, n)``.
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds, shape ``(n,)``.
        upper: Upper bounds, shape ``(n,)``.
        x: Primal point (joint velocities), shape ``(n,)``.
        u: Multipliers of ``C x = d``, shape ``(p,)``.

    Returns:
        The Euclidean norm of ``e(y)``.
    """
    p, n = C.shape
    total = 0.0
    for i in range(n):
        s = 0.0
        for j in range(p):
            s += C[j, i] * u[j]
        s = min(max(s, lower[i]), upper[i])
        r = x[i] - s
        total += r * r
    for j in range(p):
        s = -d[j]
        for i in range(n):
            s += C[j, i] * x[i]
        total += s * s
    return math.sqrt(total)


def _as_f64(a: ArrayLike) -> FloatArray:
    """``a`` as a C-contiguous float64 array (no copy when it already is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def as_arrays(
    C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Convert a QP2 instance to C-contiguous float64 arrays and check the shapes only.

    The values are checked by :func:`check_problem_kernel` (see :func:`as_problem`); solvers
    call it inside their compiled entry point to save a dispatch.

    Args:
        C: Constraint matrix, shape ``(p, n)`` (``p = 0`` allowed: no equality constraint).
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds, shape ``(n,)``; ``−inf`` for none.
        upper: Upper bounds, shape ``(n,)``; ``+inf`` for none.

    Returns:
        The four arrays (the inputs themselves when they already are C-contiguous float64).

    Raises:
        ConfigError: If a shape does not match.
    """
    C = _as_f64(C)
    d = _as_f64(d)
    lower = _as_f64(lower)
    upper = _as_f64(upper)
    if C.ndim != 2:
        raise ConfigError(f"C of the QP must be a 2-D array (p, n); got shape {C.shape}")
    p, n = C.shape
    if d.shape != (p,) or lower.shape != (n,) or upper.shape != (n,):
        raise ConfigError(
            f"QP shapes do not match: C {C.shape} needs d ({p},), lower and upper ({n},); "
            f"got d {d.shape}, lower {lower.shape}, upper {upper.shape}"
        )
    return C, d, lower, upper


def raise_for_problem_code(code: int) -> None:
    """Raise the ``ConfigError`` (a ``ValueError``) for a code of :func:`check_problem_kernel`.

    Args:
        code: A return value of :func:`check_problem_kernel`.

    Raises:
        ConfigError: Unless ``code`` is :data:`PROBLEM_OK`.
    """
    if code != PROBLEM_OK:
        raise ConfigError(_PROBLEM_MESSAGES.get(code, f"malformed QP (code {code})"))


def as_problem(
    C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Convert and check a QP2 instance ``(C, d, lower, upper)``.

    Args:
        C: Constraint matrix, shape ``(p, n)`` (``p = 0`` allowed: no equality constraint).
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds, shape ``(n,)``; ``−inf`` for none.
        upper: Upper bounds, shape ``(n,)``; ``+inf`` for none.

    Returns:
        The four arrays as C-contiguous float64 arrays (the inputs themselves when they
        already are).

    Raises:
        ConfigError: If a shape does not match, ``C`` or ``d`` is not finite, a bound is NaN or
            ``lower > upper`` somewhere.
    """
    C, d, lower, upper = as_arrays(C, d, lower, upper)
    raise_for_problem_code(check_problem_kernel(C, d, lower, upper))
    return C, d, lower, upper


def kkt_residual(
    C: ArrayLike,
    d: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    x: ArrayLike,
    u: ArrayLike,
) -> float:
    """``‖e(y)‖₂`` of Eq. (26) at the primal–dual pair ``y = [x; u]``.

    With ``Q = [[I, −Cᵀ], [C, 0]]`` and ``z = [0; −d]`` of Eq. (22),
    ``e(y) = y − P_Ω(y − (Qy + z)) = [x − clip(Cᵀu, lower, upper); Cx − d]``; it is zero iff
    ``(x, u)`` solves QP2 (Eq. (24)).

    Args:
        C: Constraint matrix, shape ``(p, n)``.
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds, shape ``(n,)``.
        upper: Upper bounds, shape ``(n,)``.
        x: Primal point, shape ``(n,)``.
        u: Multipliers of ``C x = d`` (sign convention of Eq. (21): ``x = clip(Cᵀu)`` at the
            optimum), shape ``(p,)``.

    Returns:
        The residual, a float (``inf`` if ``x`` or ``u`` is not finite).

    Raises:
        ValueError: If the problem is malformed (see :func:`as_problem`) or ``x``/``u`` have the
            wrong shape.
    """
    C, d, lower, upper = as_problem(C, d, lower, upper)
    x = _as_f64(x)
    u = _as_f64(u)
    p, n = C.shape
    if x.shape != (n,) or u.shape != (p,):
        raise ConfigError(f"x must have shape ({n},) and u ({p},); got {x.shape} and {u.shape}")
    r = float(kkt_residual_kernel(C, d, lower, upper, x, u))
    return r if math.isfinite(r) else math.inf


class Solver(abc.ABC):
    """A solver of QP2 (Eqs. (18)-(20)); instances keep a warm start between calls.

    Subclasses set :attr:`name` (the registry name) and implement :meth:`solve`; they record
    the statistics of the last call in ``_residual``, ``_iterations``, ``_converged`` and the
    multipliers in ``_u``.

    Attributes:
        name: Registry name of the solver (``"lvi"``, ``"exact"``, ``"qpsolvers:daqp"``, ...).
    """

    name: ClassVar[str]

    def __init__(self) -> None:
        self._residual: float = math.nan
        self._iterations: int = 0
        self._converged: bool = False
        self._u: FloatArray = np.zeros(0)

    @abc.abstractmethod
    def solve(self, C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
        """Solve QP2: minimize ``½ xᵀx`` s.t. ``C x = d``, ``lower ≤ x ≤ upper``.

        Args:
            C: Constraint matrix ``[J; A]``, shape ``(p, n)``.
            d: Right-hand side, shape ``(p,)``.
            lower: Lower bounds of ``x``, shape ``(n,)``.
            upper: Upper bounds of ``x``, shape ``(n,)``.

        Returns:
            ``x``, shape ``(n,)``, always finite and inside ``[lower, upper]``, a new array.
            Whether it solves the QP is told by :attr:`converged` and :attr:`residual`.
        """

    def reset(self) -> None:
        """Forget the warm start: the next call starts from ``y = 0``."""
        self._u = np.zeros(0)

    @property
    def residual(self) -> float:
        """``‖e(y)‖₂`` (Eq. (26)) at the pair ``(x, u)`` returned by the last call (NaN before)."""
        return self._residual

    @property
    def iterations(self) -> int:
        """Number of iterations done by the last call (0 before any call)."""
        return self._iterations

    @property
    def converged(self) -> bool:
        """Whether the last call met the solver's stopping test (False before any call)."""
        return self._converged

    @property
    def multipliers(self) -> FloatArray:
        """A copy of the multipliers ``u`` of ``C x = d`` (Eq. (21)) of the last call.

        At the optimum ``x = clip(Cᵀu, lower, upper)``. Empty before any call.
        """
        return self._u.copy()
