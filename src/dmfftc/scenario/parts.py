"""Settings of the parts of a scenario: controller, estimator, observer, plant."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, Strict, WithJsonSchema
from pydantic.dataclasses import dataclass

from dmfftc.errors import UnknownNameError
from dmfftc.runtime.config import HealthConfig, SafetyConfig
from dmfftc.validation import (
    AS_TUPLE,
    STRICT,
    Finite,
    NonNegative,
    NonNegativeInt,
    Positive,
    PositiveInt,
    config_errors,
    member_of,
    one_line,
)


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

CONTROLLER_KINDS: tuple[str, ...] = ("model-free", "model-based", "pseudoinverse")
ControllerKind = Annotated[
    str,
    Strict(),
    AfterValidator(member_of(CONTROLLER_KINDS)),
    WithJsonSchema({"type": "string", "enum": list(CONTROLLER_KINDS)}),
]
Feedback = Annotated[
    str,
    Strict(),
    AfterValidator(member_of(("measured", "model"))),
    WithJsonSchema({"type": "string", "enum": ["measured", "model"]}),
]


def _registered(key: str, what: str, valid: Callable[[], Sequence[str]]) -> Callable[[str], str]:
    """An ``AfterValidator`` function: ``name`` must be one of ``valid()`` (a registry read
    when the value is checked, so registries import lazily)."""

    def check(name: str) -> str:
        names = list(valid())
        if name not in names:
            raise UnknownNameError(
                f"{key}: {what}{one_line(repr(name))} is unknown; valid: {', '.join(names)}"
            )
        return name

    return check


def _solvers() -> list[str]:
    from dmfftc.solver import SOLVERS

    return sorted(SOLVERS)


def _estimators() -> list[str]:
    from dmfftc.estimator import AUTO, available_estimators

    return [AUTO, *available_estimators()]


def _objectives() -> list[str]:
    from dmfftc.objective import objective_names

    return list(objective_names())


_solver_name = _registered("controller.solver", "solver ", _solvers)
_estimator_name = _registered("estimator.kind", "estimator ", _estimators)
_objective_name = _registered("controller.objective", "", _objectives)


@config_errors("controller")
@dataclass(frozen=True, config=STRICT)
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
        objective: QP2's objective by name (:func:`dmfftc.objective.objective_names`;
            ``min-norm``, the paper's, is the default).
    """

    kind: ControllerKind = "model-free"
    mu1: Positive = 100.0
    beta: Positive = 10.0
    solver: Annotated[str, AfterValidator(_solver_name)] = "exact"
    iterations: PositiveInt = 50
    tol: NonNegative = 0.0
    feedback: Feedback = "measured"
    damping: NonNegative = 0.0
    objective: Annotated[str, AfterValidator(_objective_name)] = "min-norm"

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


@config_errors("estimator")
@dataclass(frozen=True, config=STRICT)
class EstimatorConfig:
    """Settings of the Jacobian estimator (Sec. IV).

    Args:
        kind: estimator name (``ds1``, ``ds2``, ``broyden``, ``kalman``, ``rls``,
            ``fused``), or ``auto`` (the default): ``fused`` when the scenario's sensors
            declare noise, a camera rate or a latency, ``ds1`` (the paper's DS-I) on
            ideal sensors (:func:`dmfftc.estimator.resolve_estimator`).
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

    kind: Annotated[str, AfterValidator(_estimator_name)] = "auto"
    mu2: NonNegative = 100.0
    min_speed: NonNegative = 1e-5
    babble_step: Annotated[float, Field(gt=0, le=math.pi, allow_inf_nan=False)] = 1e-3
    babble_scheme: Literal["forward", "central"] = "forward"
    babble_samples: NonNegativeInt = 0
    params: Mapping[str, Any] = field(default_factory=dict)
    filter_tau: NonNegative = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", FrozenParams(self.params))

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


@config_errors("observer")
@dataclass(frozen=True, config=STRICT)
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
        fast_lock, fast_ratio, fast_sigmas, fast_samples, fast_window: the sliding-window
            displacement test for locks that runs beside the observer (not in the paper;
            ``fast_lock = false`` leaves the paper's observer alone).
        confidence, sigma_std_max, release_conditioning: under encoder noise, the
            confidence [std] of degraded/recovered verdicts, the largest std of an
            effectiveness estimate that decisions use, and the conditioning of the
            estimated free Jacobian below which old lock beliefs are released
            (docs/observer.md).

    See docs/observer.md for the reading of Sec. V and the decision rule.
    """

    mu3: Positive = 100.0
    k1: Positive = 200.0
    k2: Positive = 100.0
    order: Annotated[int, Strict(), Field(ge=1, le=2)] = 2
    min_command: NonNegative | None = None
    lock_level: Finite = 0.2
    lock_release: Finite = 0.35
    degrade_level: Finite = 0.8
    recover_level: Finite = 0.9
    lock_persistence: NonNegative = 0.002
    degrade_persistence: NonNegative = 0.1
    recover_persistence: NonNegative = 0.02
    probe_speed: Positive | None = None
    probe_period: Positive = 1.0
    probe_duration: NonNegative = 0.1
    fast_lock: bool = True
    fast_ratio: NonNegative = 0.2
    fast_sigmas: NonNegative = 6.0
    fast_samples: PositiveInt = 1
    fast_window: Positive = 0.5
    confidence: Positive = 3.0
    sigma_std_max: NonNegative = 0.03
    release_conditioning: NonNegative = 0.05

    def build(self, n_joints: int, dt: float, noise_std: float) -> Any:
        """A :class:`~dmfftc.detector.FaultDetector` driving a fresh observer."""
        from dmfftc.detector import SETTINGS, FaultDetector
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
        det = {k: getattr(self, k) for k in SETTINGS}
        return FaultDetector(obs, **det)


PLANT_KINDS: tuple[str, ...] = ("kinematic", "mujoco")
PlantKind = Annotated[
    str,
    Strict(),
    AfterValidator(member_of(PLANT_KINDS)),
    WithJsonSchema({"type": "string", "enum": list(PLANT_KINDS)}),
]


def _model_name(model: str) -> str:
    """``dh``, ``dm-control-jaco`` or an MJCF file that exists and is XML."""
    if model in ("dh", "dm-control-jaco"):
        return model
    path = Path(model)
    if not path.is_file():
        raise ValueError("must be 'dh', 'dm-control-jaco' or the path of an MJCF (.xml) file")
    try:
        head = path.read_bytes()[:4096].lstrip()
    except OSError as exc:
        raise ValueError(f"cannot be read ({exc.strerror})") from None
    if not head.startswith(b"<"):
        raise ValueError("is not an MJCF (XML) file")
    return model


@config_errors("plant")
@dataclass(frozen=True, config=STRICT)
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

    kind: PlantKind = "kinematic"
    model: Annotated[str, AfterValidator(_model_name)] = "dh"
    joints: Annotated[tuple[str, ...], AS_TUPLE] = ()
    site: str = "ee"
    tool_length: NonNegative = 0.0
    timestep: Positive = 5e-4
    servo_time_constant: Positive = 1e-4
    lock_damping: Positive = 1e9
