"""Settings of the parts of a scenario: controller, estimator, observer, plant."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from dmfftc.errors import ConfigError
from dmfftc.runtime.config import HealthConfig, SafetyConfig


class FrozenParams(dict[str, Any]):
    """A read-only, hashable, picklable dict (an estimator's ``params``)."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))

    def __reduce__(self) -> tuple[Any, ...]:
        return (FrozenParams, (dict(self),))

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("estimator.params is read-only; use dataclasses.replace")

    __setitem__ = __delitem__ = _read_only
    clear = pop = popitem = setdefault = update = _read_only


__all__ = [
    "CONTROLLER_KINDS",
    "PLANT_KINDS",
    "ControllerConfig",
    "EstimatorConfig",
    "HealthConfig",
    "ObserverConfig",
    "PlantConfig",
    "SafetyConfig",
]

CONTROLLER_KINDS = ("model-free", "model-based", "pseudoinverse")


def _positive(value: float, name: str, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a finite number > 0 [{unit}], got {value}")
    return v


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the QP and its solver (Sec. III).

    Args:
        kind: ``model-free`` (the paper's DMFFTC), ``model-based`` (the same QP on the
            Jacobian of a kinematic model: the paper's comparison, Sec. VI-D) or
            ``pseudoinverse`` (locked columns removed, damped pseudoinverse of the model).
        mu1: tracking gain μ1 [1/s], Eq. (10).
        beta: joint-limit conversion gain β [1/s], Eq. (17).
        solver: QP solver name (see :func:`dmfftc.solver.available_solvers`).
        iterations: ``lvi`` iterations per control step.
        tol: ``lvi`` early-stop residual tolerance (0: always run all iterations).
        feedback: for model-based kinds: ``measured`` (the error term uses the measured
            r_e, as the model-free scheme does) or ``model`` (r_e computed by the model's
            forward kinematics: no end-effector sensor).
        damping: ``pseudoinverse`` damping λ [m].
    """

    kind: str = "model-free"
    mu1: float = 100.0
    beta: float = 10.0
    solver: str = "exact"
    iterations: int = 50
    tol: float = 0.0
    feedback: str = "measured"
    damping: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_KINDS:
            raise ConfigError(
                f"controller.kind must be one of {', '.join(CONTROLLER_KINDS)}, got {self.kind!r}"
            )
        if self.feedback not in ("measured", "model"):
            raise ConfigError(
                f"controller.feedback must be 'measured' or 'model', got {self.feedback!r}"
            )
        damping = float(self.damping)
        if not (math.isfinite(damping) and damping >= 0):
            raise ConfigError(
                f"controller.damping must be a finite number >= 0 [m], got {self.damping}"
            )
        object.__setattr__(self, "damping", damping)
        object.__setattr__(self, "mu1", _positive(self.mu1, "controller.mu1", "1/s"))
        object.__setattr__(self, "beta", _positive(self.beta, "controller.beta", "1/s"))
        if not isinstance(self.solver, str) or not self.solver:
            raise ConfigError(f"controller.solver must be a solver name, got {self.solver!r}")
        if (
            isinstance(self.iterations, bool)
            or not isinstance(self.iterations, int)
            or self.iterations < 1
        ):
            raise ConfigError(
                f"controller.iterations must be an integer >= 1, got {self.iterations!r}"
            )
        tol = float(self.tol)
        if not (math.isfinite(tol) and tol >= 0):
            raise ConfigError(f"controller.tol must be a finite number >= 0, got {self.tol}")
        object.__setattr__(self, "tol", tol)

    def solver_options(self) -> dict[str, Any]:
        """Keyword options for :func:`dmfftc.solver.make_solver` of this solver."""
        if self.solver == "lvi":
            return {"iterations": self.iterations, "tol": self.tol}
        return {}

    def label(self) -> str:
        """``exact``, ``lvi×50``, ``model-based/exact``, ...: as shown in reports."""
        if self.kind == "pseudoinverse":
            return "pseudoinverse" + (f" λ={self.damping:g}" if self.damping else "")
        solver = f"lvi×{self.iterations}" if self.solver == "lvi" else self.solver
        if self.kind == "model-based":
            return f"model-based/{solver}" + (" (open loop)" if self.feedback == "model" else "")
        return solver


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of the Jacobian estimator (Sec. IV).

    Args:
        kind: estimator name (``ds1``, ``ds2``, ``broyden``, ``kalman``, ``rls``).
        mu2: estimator gain μ2 [1/s], Eq. (35).
        min_speed: hold the estimate when ‖θ̇‖ is below this [rad/s].
        babble_step: motor-babbling probe Δθ [rad] (Sec. IV-B).
        babble_scheme: ``forward`` (paper) or ``central`` differences.
        babble_samples: samples averaged at each babbling probe pose (0: automatic, 10 when
            sensor noise is declared and every sample is fresh, else 1).
        params: options of that estimator beyond ``mu2``/``min_speed`` (e.g. ``forgetting``
            for ``rls``, ``q`` and ``r`` for ``kalman``; see docs/estimators.md).
        filter_tau: time constant [s] of the second-order low-pass prefilter of the
            estimator's inputs (0: none, as in the paper; see
            :class:`~dmfftc.estimator.filtered.FilteredEstimator`).
    """

    kind: str = "ds1"
    mu2: float = 100.0
    min_speed: float = 1e-5
    babble_step: float = 1e-3
    babble_scheme: str = "forward"
    babble_samples: int = 0
    params: Mapping[str, Any] = field(default_factory=dict)
    filter_tau: float = 0.0

    def __post_init__(self) -> None:
        ft = float(self.filter_tau)
        if not (math.isfinite(ft) and ft >= 0):
            raise ConfigError(f"estimator.filter_tau must be >= 0 [s], got {self.filter_tau}")
        object.__setattr__(self, "filter_tau", ft)
        if not isinstance(self.params, Mapping):
            raise ConfigError(f"estimator.params must be a table, got {self.params!r}")
        object.__setattr__(self, "params", FrozenParams(self.params))
        mu2 = float(self.mu2)
        if not (math.isfinite(mu2) and mu2 >= 0):
            raise ConfigError(f"estimator.mu2 must be a finite number >= 0 [1/s], got {self.mu2}")
        object.__setattr__(self, "mu2", mu2)
        ms = float(self.min_speed)
        if not (math.isfinite(ms) and ms >= 0):
            raise ConfigError(f"estimator.min_speed must be >= 0 [rad/s], got {self.min_speed}")
        object.__setattr__(self, "min_speed", ms)
        object.__setattr__(
            self, "babble_step", _positive(self.babble_step, "estimator.babble_step", "rad")
        )
        bs = self.babble_samples
        if isinstance(bs, bool) or not isinstance(bs, int) or bs < 0:
            raise ConfigError(
                f"estimator.babble_samples must be an integer >= 0 (0: automatic), got {bs!r}"
            )
        if self.babble_scheme not in ("forward", "central"):
            raise ConfigError(
                f"estimator.babble_scheme must be 'forward' or 'central', "
                f"got {self.babble_scheme!r}"
            )

    def options(self) -> dict[str, Any]:
        """Keyword options for :func:`dmfftc.estimator.make_estimator`.

        ``mu2`` and ``min_speed`` go to the estimators that take them; ``params`` go
        as they are (and are checked by :func:`~dmfftc.estimator.make_estimator`).
        """
        from dmfftc.estimator import estimator_options

        accepted = estimator_options(self.kind)
        out: dict[str, Any] = {k: getattr(self, k) for k in ("mu2", "min_speed") if k in accepted}
        out.update(self.params)
        return out


@dataclass(frozen=True)
class ObserverConfig:
    """The joint-state observer (Sec. V) and its detector, for ``detect`` runs.

    Args:
        mu3, k1, k2: the paper's gains [1/s] (Sec. VI-H: 100, 200, 100).
        order: 1 (Euler) or 2 (Euler, then Taylor–Zhang, Eqs. (62)–(66)).
        min_command: excitation threshold [rad/s] (default: from the encoder noise).
        lock_level, lock_release, degrade_level, recover_level: thresholds on σ̂.
        lock_persistence, degrade_persistence, recover_persistence: persistence [s].
        probe_speed: recovery-probe speed [rad/s] (default from ``min_command``).
        probe_period, probe_duration: recovery probes of a joint believed locked [s].
        fast_lock, fast_ratio, fast_sigmas, fast_samples: the one-step motion test for
            locks that runs beside the observer (not in the paper; ``fast_lock = false``
            leaves the paper's observer alone).

    See docs/observer.md for the reading of Sec. V and the decision rule.
    """

    mu3: float = 100.0
    k1: float = 200.0
    k2: float = 100.0
    order: int = 2
    min_command: float | None = None
    lock_level: float = 0.2
    lock_release: float = 0.35
    degrade_level: float = 0.8
    recover_level: float = 0.9
    lock_persistence: float = 0.002
    degrade_persistence: float = 0.1
    recover_persistence: float = 0.02
    probe_speed: float | None = None
    probe_period: float = 1.0
    probe_duration: float = 0.1
    fast_lock: bool = True
    fast_ratio: float = 0.1
    fast_sigmas: float = 8.0
    fast_samples: int = 1

    def build(self, n_joints: int, dt: float, noise_std: float) -> Any:
        """A :class:`~dmfftc.detector.FaultDetector` driving a fresh observer."""
        from dmfftc.detector import FaultDetector
        from dmfftc.observer import JointStateObserver

        obs = JointStateObserver(
            n_joints,
            dt,
            self.mu3,
            self.k1,
            self.k2,
            order=self.order,
            noise_std=noise_std,
            min_command=self.min_command,
        )
        det = {
            k: getattr(self, k)
            for k in (
                "lock_level",
                "lock_release",
                "degrade_level",
                "recover_level",
                "lock_persistence",
                "degrade_persistence",
                "recover_persistence",
                "probe_speed",
                "probe_period",
                "probe_duration",
                "fast_lock",
                "fast_ratio",
                "fast_sigmas",
                "fast_samples",
            )
        }
        return FaultDetector(obs, **det)


PLANT_KINDS = ("kinematic", "mujoco")


@dataclass(frozen=True)
class PlantConfig:
    """Which simulated robot runs the scenario.

    Args:
        kind: ``kinematic`` (the paper's simulations) or ``mujoco`` (physics; needs the
            ``mujoco`` extra).
        model: for ``mujoco``: ``dh`` (an MJCF built from the scenario's DH table),
            ``dm-control-jaco`` (the Jaco arm shipped by dm-control), or the path of an
            MJCF file (then ``joints`` and ``site`` name the arm's joints and end-effector).
        joints: hinge joint names of an MJCF file, in controller order.
        site: end-effector site of an MJCF file.
        tool_length: for ``dm-control-jaco``: the pen beyond the wrist site [m].
        timestep: physics step [s]; the control gap must be a multiple of it.
        servo_time_constant: velocity-servo time constant [s].
        lock_damping: joint damping that makes a locked joint stand still [N·m·s/rad].
    """

    kind: str = "kinematic"
    model: str = "dh"
    joints: tuple[str, ...] = ()
    site: str = "ee"
    tool_length: float = 0.0
    timestep: float = 5e-4
    servo_time_constant: float = 1e-4
    lock_damping: float = 1e9

    def __post_init__(self) -> None:
        if self.kind not in PLANT_KINDS:
            raise ConfigError(
                f"plant.kind must be one of {', '.join(PLANT_KINDS)}, got {self.kind!r}"
            )
        object.__setattr__(self, "joints", tuple(str(j) for j in self.joints))
        for name, unit in (
            ("timestep", "s"),
            ("servo_time_constant", "s"),
            ("lock_damping", "N·m·s/rad"),
        ):
            _positive(getattr(self, name), f"plant.{name}", unit)
        tl = float(self.tool_length)
        if not (math.isfinite(tl) and tl >= 0):
            raise ConfigError(f"plant.tool_length must be >= 0 [m], got {self.tool_length}")
