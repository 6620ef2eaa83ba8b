"""The DMFFTC controller: QP2 of Sec. III on a Jacobian learned online (Sec. IV).

At each control instant k the controller receives a :class:`~dmfftc.plant.Measurement`
(joint angles ``θ_k`` and end-effector position ``r_{e,k}``: nothing else), updates
its Jacobian estimate, and solves

.. math::

    \\min_{\\dot\\theta} \\tfrac12 \\dot\\theta^T\\dot\\theta \\quad\\text{s.t.}\\quad
    \\underbrace{\\begin{bmatrix} \\hat J \\\\ A \\end{bmatrix}}_{C} \\dot\\theta =
    \\underbrace{\\begin{bmatrix} \\dot r_d + \\mu_1 (r_d - r_e) \\\\ 0 \\end{bmatrix}}_{d},
    \\quad \\xi^- \\le \\dot\\theta \\le \\xi^+

(Eqs. (12)–(20)), with the joint-limit conversion of Eq. (17),
``ξ⁻ = max(β(θ⁻ − θ), θ̇⁻)``, ``ξ⁺ = min(β(θ⁺ − θ), θ̇⁺)``. The fault matrix ``A``
(Eq. (7)) has one unit row per joint known to be locked; a joint known to be
degraded has its ``ξ±`` tightened to ``±speed_limit`` (Sec. VI-F).

Safety: measurements of the wrong shape or dtype raise
:class:`~dmfftc.errors.MeasurementError` before any compiled kernel reads them; a
non-finite measurement is rejected (the command is zero and the estimator restarts its
differences at the next good sample); the command passes the safety clamp
(:func:`~dmfftc.runtime.safety.clamp_command`: finite, within the speed and degraded
limits, only back toward the range past an angle limit, exactly zero on locked joints).
The streaming runtime :class:`dmfftc.Controller` adds the outlier gate and the health
monitor around this class.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from dmfftc.errors import ConfigError, EstimatorDivergedError, InfeasibleError, MeasurementError
from dmfftc.estimator.base import Estimator
from dmfftc.kernel_options import LEAF
from dmfftc.objective import Objective, solve_with_objective
from dmfftc.plant.base import Measurement
from dmfftc.runtime.guard import as_vector
from dmfftc.runtime.safety import clamp_kernel
from dmfftc.solver.base import Solver

__all__ = ["DMFFTCController", "assemble_qp"]

FloatArray = npt.NDArray[np.float64]
#: ``(runs_compiled, step_compiled)`` of :mod:`dmfftc.controller_step`, imported at the first
#: step (that module imports this one, and ``import dmfftc`` does not need it); an import
#: statement inside every step cost 1-2 µs of its 11.
_COMPILED_STEP: tuple[Any, Any] | None = None


def _compiled_step() -> tuple[Any, Any]:
    """Import :mod:`dmfftc.controller_step` once; its ``(runs_compiled, step_compiled)``."""
    global _COMPILED_STEP
    from dmfftc.controller_step import runs_compiled, step_compiled

    _COMPILED_STEP = (runs_compiled, step_compiled)
    return _COMPILED_STEP


@njit(cache=True)
def all_finite(a: FloatArray) -> bool:
    """Whether every entry of ``a`` (any shape) is finite (one compiled pass, no warnings)."""
    for v in a.flat:  # noqa: SIM110 (a generator in all() does not compile in numba)
        if not math.isfinite(v):
            return False
    return True


@njit(**LEAF)
def assemble_qp(
    J: FloatArray,
    locked: npt.NDArray[np.bool_],
    r_d: FloatArray,
    rd_dot: FloatArray,
    r_e: FloatArray,
    theta: FloatArray,
    mu1: float,
    beta: float,
    theta_lo: FloatArray,
    theta_hi: FloatArray,
    vmax: FloatArray,
    speed_limit: FloatArray,
    C: FloatArray,
    d: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
) -> None:
    """Fill QP2's ``C``, ``d`` (Eqs. (13), (14), (19)) and ``ξ±`` (Eqs. (15), (17)) in place.

    Rows ``0..m−1`` of ``C`` are ``Ĵ``; the unit rows of ``A`` (already in place
    below them) are not touched. Locked joints keep 0 inside their bounds so that ``A θ̇ = 0`` is
    feasible even at a joint limit.
    """
    m = J.shape[0]
    n = J.shape[1]
    for i in range(m):
        for j in range(n):
            C[i, j] = J[i, j]
        d[i] = rd_dot[i] + mu1 * (r_d[i] - r_e[i])  # Eq. (11)/(13)
    for j in range(n):
        v = min(vmax[j], speed_limit[j])
        low = max(beta * (theta_lo[j] - theta[j]), -v)  # Eq. (17)
        high = min(beta * (theta_hi[j] - theta[j]), v)
        if low > high:  # beyond a limit by more than the speed allows: stop moving outwards
            if high < 0.0:
                low = high
            else:
                high = low
        if locked[j]:
            low = min(low, 0.0)
            high = max(high, 0.0)
        lo[j] = low
        hi[j] = high


class DMFFTCController:
    """Model-free fault-tolerant tracking controller (the paper's Fig. 2).

    Args:
        n_joints: n.
        task_dim: m (3 for the paper's position task).
        dt: sampling gap φ [s].
        mu1: tracking gain μ1 [1/s] of Eq. (10); μ1 φ must be < 2 for the loop to be stable.
        beta: limit-conversion gain β [1/s] of Eq. (17).
        joint_lower, joint_upper: joint-angle limits θ± [rad] (datasheet values, ±inf for none).
        velocity_limit: joint-speed limits θ̇⁺ = −θ̇⁻ [rad/s] (inf for none).
        solver: a QP2 solver (see :mod:`dmfftc.solver`).
        estimator: a Jacobian estimator (see :mod:`dmfftc.estimator`).
        rank_tol: smallest admissible ratio of singular values of the estimated
            Jacobian of the free joints when the set of locked joints changes.
        position_model: for the model-based baseline only: when given, the error term
            of Eq. (13) uses ``position_model(θ)`` instead of the measured ``r_e``
            (a controller without end-effector feedback). ``None`` (default): measured.
    """

    #: QP2's objective when not the paper's min-norm (see :mod:`dmfftc.objective`).
    objective: Objective | None = None
    #: Run :meth:`step_checked` in one compiled call where the components allow it
    #: (:mod:`dmfftc.controller_step`: the same results, bit for bit); ``False``: the step
    #: in Python, kernel by kernel (for a comparison or a debugger).
    compiled: bool = True

    def __init__(
        self,
        *,
        n_joints: int,
        task_dim: int,
        dt: float,
        mu1: float,
        beta: float,
        joint_lower: np.ndarray,
        joint_upper: np.ndarray,
        velocity_limit: np.ndarray,
        solver: Solver,
        estimator: Estimator,
        rank_tol: float = 1e-6,
        position_model: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        if not (math.isfinite(mu1) and mu1 > 0):
            raise ConfigError(f"controller.mu1 must be > 0 [1/s], got {mu1}")
        if mu1 * dt >= 2.0:
            raise ConfigError(
                f"controller.mu1 * dt = {mu1 * dt:g} must be < 2 for the discrete "
                f"loop to be stable; lower mu1 or dt"
            )
        if not (math.isfinite(beta) and beta > 0):
            raise ConfigError(f"controller.beta must be > 0 [1/s], got {beta}")
        self.n = n_joints
        self.m = task_dim
        self.dt = dt
        self.mu1 = float(mu1)
        self.beta = float(beta)
        self.theta_lo = np.asarray(joint_lower, dtype=float).copy()
        self.theta_hi = np.asarray(joint_upper, dtype=float).copy()
        self.vmax = np.asarray(velocity_limit, dtype=float).copy()
        self.solver = solver
        self.estimator = estimator
        self.rank_tol = rank_tol
        self.position_model = position_model
        self._locked = np.zeros(n_joints, dtype=bool)
        self._locked_idx = np.zeros(0, dtype=np.int64)
        self._locked_key = self._locked.tobytes()
        self._C = np.zeros((task_dim, n_joints))
        self._d = np.zeros(task_dim)
        self._lo = np.zeros(n_joints)
        self._hi = np.zeros(n_joints)
        self._restart = False
        self.rejected_measurements = 0
        self.estimator_failures = 0
        #: Steps whose solver returned a non-finite command (sent as 0: the joints held);
        #: never with the built-in solvers, possible with a registered one.
        self.solver_failures = 0
        self._J_good = np.zeros((task_dim, n_joints))
        self._J0_norm = 0.0
        #: An estimate with ‖Ĵ‖_F above this multiple of ‖J0‖_F has blown up.
        self.blowup_ratio = 1e3
        for name, a in (
            ("limits.lower", self.theta_lo),
            ("limits.upper", self.theta_hi),
            ("limits.velocity", self.vmax),
        ):
            if a.shape != (n_joints,):
                raise ConfigError(f"{name} must have {n_joints} entries, got shape {a.shape}")

    @property
    def J(self) -> np.ndarray:
        """The current Jacobian estimate (m×n)."""
        return self.estimator.J

    @property
    def residual(self) -> float:
        """The residual ‖e(y)‖ (Eq. (26)) the solver left at the last step."""
        return self.solver.residual

    def reset(self, measurement: Measurement, J0: np.ndarray) -> None:
        """Start at ``measurement`` with the babbling estimate ``J0``."""
        theta = as_vector(measurement.theta, self.n, "measurement.theta")
        r_e = as_vector(measurement.position, self.m, "measurement.position")
        J0 = np.asarray(J0, dtype=float)
        if J0.shape != (self.m, self.n):
            raise MeasurementError(f"J0 must be {self.m}×{self.n}, got shape {J0.shape}")
        self.estimator.reset(J0, theta, r_e)
        self._J_good[:] = self.estimator.J
        self._J0_norm = float(np.linalg.norm(J0))
        self.estimator_failures = 0
        self.solver_failures = 0
        self.solver.reset()
        self._set_locked(np.zeros(self.n, dtype=bool), check=False)
        self._restart = False
        self.rejected_measurements = 0

    def _set_locked(self, locked: np.ndarray, check: bool = True) -> None:
        locked = np.asarray(locked, dtype=bool).copy()
        idx = np.flatnonzero(locked)
        if check:
            self.check_rank(locked)
        C = np.zeros((self.m + len(idx), self.n))
        for r, j in enumerate(idx):
            C[self.m + r, j] = 1.0  # Eq. (7): one unit row per locked joint
        self._C = C
        self._d = np.zeros(self.m + len(idx))
        self._locked = locked
        self._locked_idx = idx
        self._locked_key = locked.tobytes()

    def feasible(self, locked: np.ndarray) -> bool:
        """Whether the task can be served with ``locked`` joints (from the estimate Ĵ)."""
        try:
            self.check_rank(np.asarray(locked, dtype=bool))
        except InfeasibleError:
            return False
        return True

    def reject(self) -> None:
        """Skip this sample (the runtime's gate rejected it): restart the differences next time."""
        self._restart = True

    @property
    def J0_norm(self) -> float:
        """‖J0‖_F [m/rad] of the babbling estimate given to :meth:`reset` (0 before it): the
        scale against which ``blowup_ratio`` judges the estimate at a change of the faults."""
        return self._J0_norm

    def check_rank(self, locked: npt.ArrayLike, J: npt.ArrayLike | None = None) -> None:
        """Raise unless the task can be served with the ``locked`` joints, on the estimate ``J``.

        Args:
            locked: n booleans, True for a locked joint.
            J: m×n estimate [m/rad]; default the estimator's own (the fast engine passes its
                loop's).

        Raises:
            ConfigError: ``locked`` or ``J`` has the wrong shape.
            EstimatorDivergedError: ‖J‖_F exceeds ``blowup_ratio`` × ‖J0‖_F (or is not finite).
            InfeasibleError: fewer than m joints are free, or their columns of ``J`` have rank
                below m (``rank_tol``).
        """
        mask = np.asarray(locked)
        if mask.shape != (self.n,) or mask.dtype != bool:
            raise ConfigError(
                f"locked must be {self.n} booleans, got shape {mask.shape} of {mask.dtype}"
            )
        est = self.estimator.J if J is None else np.asarray(J, dtype=float)
        if est.shape != (self.m, self.n):
            raise ConfigError(f"J must be {self.m}×{self.n} [m/rad], got shape {est.shape}")
        free = ~mask
        idx = np.flatnonzero(mask)
        names = ("joints " if len(idx) > 1 else "joint ") + (
            ", ".join(str(j + 1) for j in idx) or "none"
        )
        verb = "are" if len(idx) > 1 else "is"
        norm = float(np.sqrt(np.sum(est * est)))
        if not norm <= self.blowup_ratio * max(self._J0_norm, 1e-12):
            raise EstimatorDivergedError(
                f"the Jacobian estimate blew up (‖Ĵ‖_F = {norm:.3g}, ‖J0‖_F = "
                f"{self._J0_norm:.3g}) when the locked joints changed to {names}: the estimator "
                f"diverged, the fault set is not the cause; use a filtering estimator on noisy "
                f"sensors"
            )
        if int(free.sum()) < self.m:
            raise InfeasibleError(
                f"{names} {verb} locked: {int(free.sum())} free joint(s) cannot serve a "
                f"{self.m}-dimensional task"
            )
        s = np.linalg.svd(est[:, free], compute_uv=False)
        if not (s[-1] > self.rank_tol * max(s[0], 1e-300)):
            raise InfeasibleError(
                f"{names} {verb} locked: the free joints' estimated Jacobian has rank "
                f"< {self.m} (singular values {np.array2string(s, precision=3)}), so the "
                f"task cannot be tracked; unlock a joint or reduce the task"
            )

    def step(
        self,
        measurement: Measurement,
        r_d: np.ndarray,
        rd_dot: np.ndarray,
        locked: np.ndarray,
        speed_limit: np.ndarray,
    ) -> np.ndarray:
        """One control instant: update Ĵ, solve QP2, return the joint-velocity command [rad/s].

        Args:
            measurement: joint angles and end-effector position, measured now.
            r_d, rd_dot: desired position [m] and velocity [m/s] now.
            locked: joints known to be locked (mask, n).
            speed_limit: known speed limit per joint [rad/s] (inf for none).

        Raises:
            InfeasibleError: when the set of locked joints changes to one that
                cannot serve the task (the robot is commanded to stop first).
        """
        n, m = self.n, self.m
        theta = as_vector(measurement.theta, n, "measurement.theta")
        r_e = as_vector(measurement.position, m, "measurement.position")
        r_d = as_vector(r_d, m, "r_d")
        rd_dot = as_vector(rd_dot, m, "rd_dot")
        speed_limit = as_vector(speed_limit, n, "speed_limit")
        if not (type(locked) is np.ndarray and locked.dtype == np.bool_ and locked.shape == (n,)):
            locked = np.asarray(locked)
            if locked.shape != (n,) or locked.dtype.kind not in "bi":
                raise MeasurementError(f"locked must be a mask of {n} bools, got {locked.shape}")
            locked = locked.astype(bool)
        if theta is not measurement.theta or r_e is not measurement.position:
            measurement = Measurement(theta, r_e, measurement.t, measurement.position_t)
        return self.step_checked(measurement, r_d, rd_dot, locked, speed_limit)

    def step_checked(
        self,
        measurement: Measurement,
        r_d: np.ndarray,
        rd_dot: np.ndarray,
        locked: np.ndarray,
        speed_limit: np.ndarray,
    ) -> np.ndarray:
        """:meth:`step` on inputs already checked: contiguous float64 vectors of the right
        lengths and a bool mask (the streaming runtime checks them once at its entry)."""
        runs_compiled, step_compiled = _COMPILED_STEP or _compiled_step()
        if locked.tobytes() == self._locked_key and runs_compiled(self):
            cmd = step_compiled(self, measurement, r_d, rd_dot, speed_limit)
            if cmd is not None:  # None: an input the Python step checks and refuses
                return cmd
        theta = measurement.theta
        r_e = measurement.position
        if not (all_finite(theta) and all_finite(r_e)):
            self.rejected_measurements += 1
            self._restart = True
            return np.zeros(self.n)
        if self._restart:
            self.estimator.restart_differences(theta, r_e)
            self._restart = False
            J = self.estimator.J
        else:
            J = self.estimator.observe(measurement)
        if not all_finite(J):
            # the estimate blew up (e.g. differentiated sensor noise): fall back to the
            # last finite estimate and restart its differences; never solve with NaN
            self.estimator_failures += 1
            self.estimator.reset(self._J_good, theta, r_e)
            J = self.estimator.J
        else:
            self._J_good[:] = J
        if locked.tobytes() != self._locked_key:
            self._set_locked(locked)
        if self.position_model is not None:
            r_e = self.position_model(theta)
        else:
            # a fusing estimator's r̂ is tracked instead of the raw sample, unless it is not
            # finite (None: the raw sample; ModelJacobian's ``position`` is its
            # forward-kinematics method, not an estimate: skipped)
            fused = self.estimator.position
            if isinstance(fused, np.ndarray) and all_finite(fused):
                r_e = fused
        assemble_qp(
            J,
            self._locked,
            r_d,
            rd_dot,
            r_e,
            theta,
            self.mu1,
            self.beta,
            self.theta_lo,
            self.theta_hi,
            self.vmax,
            speed_limit,
            self._C,
            self._d,
            self._lo,
            self._hi,
        )
        x = self._solve() if self.objective is None else solve_with_objective(self, theta)
        if self._locked_idx.size:
            x[self._locked_idx] = 0.0
        if not all_finite(x):  # never with the built-in solvers: hold, and count it
            self.solver_failures += 1
            return np.zeros(self.n)
        # the final safety clamp: a no-op on a well-posed QP (Eqs. (15), (17)), the guarantee
        # when it is not (a glitch far past a limit)
        clamp_kernel(x, theta, self.theta_lo, self.theta_hi, self.vmax, speed_limit, self._locked)
        return x

    def _solve(self) -> np.ndarray:
        """Solve QP2 as assembled in ``_C``, ``_d``, ``_lo``, ``_hi`` (Eqs. (18)–(20))."""
        return self.solver.solve(self._C, self._d, self._lo, self._hi)
