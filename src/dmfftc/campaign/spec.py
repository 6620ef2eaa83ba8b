"""Campaign specifications (``dmfftc sweep SPEC.toml``) and their episodes."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as config_dataclass

from dmfftc.errors import ConfigError
from dmfftc.faults import Fault
from dmfftc.robot import DHRobot, make_robot
from dmfftc.scenario import load_scenario
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.scenario.parts import ControllerKind
from dmfftc.trajectory import trajectory_from_config
from dmfftc.validation import (
    AS_TUPLE,
    STRICT,
    NonNegative,
    NonNegativeInt,
    Positive,
    PositiveInt,
    config_errors,
    one_line,
)

__all__ = ["Episode", "SweepSpec", "episodes", "load_sweep_spec", "spec_digest", "start_poses"]

_Names = Annotated[tuple[str, ...], AS_TUPLE, Field(min_length=1)]


def _check_names(spec: SweepSpec) -> None:
    """Every solver, estimator, robot and trajectory of ``spec`` exists (before any episode)."""
    from dmfftc.compare import parse_solver
    from dmfftc.estimator import available_estimators
    from dmfftc.solver import SOLVERS

    for name in spec.solvers:
        solver, _ = parse_solver(name)
        if solver not in SOLVERS:
            raise ConfigError(
                f"sweep.solvers: solver {one_line(repr(name))} is unknown; valid: "
                f"{', '.join(sorted(SOLVERS))} (lvi:N for N iterations)"
            )
    valid_estimators = ["auto", *available_estimators()]
    for name in spec.estimators:
        if name not in valid_estimators:
            raise ConfigError(
                f"sweep.estimators: estimator {one_line(repr(name))} is unknown; valid: "
                f"{', '.join(valid_estimators)}"
            )
    for name in spec.robots:
        make_robot(name)
    for i, table in enumerate(spec.trajectories):
        try:
            trajectory_from_config(table)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"sweep.trajectories entry {i + 1}: {one_line(str(exc))}") from None


@config_errors("sweep")
@config_dataclass(frozen=True, config=STRICT)
class SweepSpec:
    """What a campaign runs: every combination of the lists below.

    Args:
        name: campaign name.
        base: scenario name or ``.toml`` file the episodes start from.
        duration: episode duration [s] (default: the base scenario's).
        robots: robot presets (default: the base scenario's robot).
        trajectories: ``[trajectory]`` tables (default: the base scenario's path).
        min_faults, max_faults: sizes of the joint subsets that fail (0 = healthy run).
        fault_joints: joints (1-based) that may fail (default: all).
        fault_kind: ``lock`` (the subsets lock at ``fault_start``).
        fault_start: onset [s].
        poses: random start poses per robot.
        pose_seed: seed of the start poses.
        pose_margin: distance kept from finite joint limits [rad].
        min_sigma: least singular value of the start pose's Jacobian, healthy and for
            every fault subset [m/rad] (away from singularities).
        noise: joint-encoder noise levels [rad] (0: none).
        controllers, solvers, estimators: as ``dmfftc compare`` (``lvi:N`` for N iterations).
        success_rmse_mm: an episode succeeds when it runs through below this RMSE [mm].
        detect: the controller is not told of the faults: the observer finds them
            (Sec. V), and each row records the detection latency.
        seed: base seed of the noise of every episode.
        objectives: QP2 objectives by name (:mod:`dmfftc.objective`; ``min-norm``: the paper's).
        reference: also run the true-model controller (the paper's objective) on every
            episode: columns ``reference_rmse_mm``, ``reference_ok``.
        oracle: also decide each episode's feasibility with the true model
            (:mod:`dmfftc.oracle`; implies ``reference``): columns ``feasible``,
            ``oracle_rmse_mm``, ``oracle_note``.
        oracle_effort: ``full`` (two optimiser starts at a 0.2 s knot gap, and two more
            true-model runs as candidate witnesses) or ``fast`` (one start at 0.5 s, no
            extra runs, a check only within 100× the threshold at the knots: 4.3× cheaper
            on an episode no run tracked; never a wrong ``yes``; docs/oracle.md).
    """

    name: Annotated[str, Field(pattern=r"^[^\x00-\x1f\x7f/\\]+$", max_length=200)] = "sweep"
    base: str = "paper-A"
    duration: Positive | None = None
    robots: Annotated[tuple[str, ...], AS_TUPLE] = ()
    trajectories: Annotated[tuple[dict[str, Any], ...], AS_TUPLE] = ()
    min_faults: NonNegativeInt = 1
    max_faults: NonNegativeInt = 2
    fault_joints: Annotated[tuple[int, ...], AS_TUPLE] = ()
    fault_kind: Literal["lock"] = "lock"
    fault_start: NonNegative = 0.0
    poses: PositiveInt = 50
    pose_seed: NonNegativeInt = 0
    pose_margin: NonNegative = 0.2
    min_sigma: NonNegative = 0.01
    noise: Annotated[tuple[NonNegative, ...], AS_TUPLE, Field(min_length=1)] = (0.0,)
    controllers: Annotated[tuple[ControllerKind, ...], AS_TUPLE, Field(min_length=1)] = (
        "model-free",
    )
    solvers: _Names = ("exact",)
    estimators: _Names = ("ds1",)
    success_rmse_mm: NonNegative = 0.01
    seed: NonNegativeInt = 0
    detect: bool = False
    objectives: _Names = ("min-norm",)
    reference: bool = False
    oracle: bool = False
    oracle_effort: Literal["full", "fast"] = "full"

    def __post_init__(self) -> None:
        _check_coverage_keys(self)
        if self.min_faults > self.max_faults:
            raise ConfigError(
                f"sweep.min_faults ({self.min_faults}) must be <= max_faults ({self.max_faults})"
            )
        _check_names(self)

    def base_config(self) -> ScenarioConfig:
        """The scenario the episodes are built from."""
        cfg = load_scenario(self.base)
        return cfg if self.duration is None else cfg.with_overrides(duration=self.duration)


def _check_coverage_keys(spec: SweepSpec) -> None:
    """Validate ``objectives``, ``reference`` and ``oracle`` (issue 14's keys)."""
    from dmfftc.objective import objective_names

    for o in spec.objectives:
        if o not in objective_names():
            raise ConfigError(
                f"sweep.objectives: '{o}' is unknown; valid: {', '.join(objective_names())}"
            )
    for name in ("reference", "oracle"):
        if not isinstance(getattr(spec, name), bool):
            raise ConfigError(f"sweep.{name} must be true or false, got {getattr(spec, name)!r}")


@dataclass(frozen=True)
class Episode:
    """One run of a campaign (joints 1-based)."""

    robot: str
    trajectory: int
    faults: tuple[int, ...]
    pose: int
    theta0: tuple[float, ...]
    noise: float
    controller: str
    solver: str
    estimator: str
    seed: int
    objective: str = "min-norm"
    digest: str = ""

    @property
    def label(self) -> str:
        """A readable name: robot, trajectory, fault subset, pose, noise, controller, ..."""
        faults = "+".join(str(j) for j in self.faults) or "none"
        return (
            f"{self.robot}|t{self.trajectory}|f{faults}|p{self.pose}|n{self.noise:g}|"
            f"{self.controller}|{self.solver}|{self.estimator}"
        ) + ("" if self.objective == "min-norm" else f"|{self.objective}")

    @property
    def key(self) -> str:
        """The hash of the resolved episode config (set by :func:`episodes`), else the label.

        Every setting that changes a result changes the key (duration, base scenario,
        start pose, gains, ...), so a resumed campaign never reuses a row of another.
        """
        return self.digest or self.label

    def config(self, base: ScenarioConfig, spec: SweepSpec) -> ScenarioConfig:
        """The scenario of this episode."""
        from dmfftc.compare import parse_solver

        robot = base.robot if self.robot == "base" else make_robot(self.robot)
        traj = (
            base.trajectory
            if self.trajectory < 0
            else trajectory_from_config(spec.trajectories[self.trajectory])
        )
        faults = (Fault("lock", self.faults, spec.fault_start),) if self.faults else ()
        solver, iterations = parse_solver(self.solver)
        cfg = replace(
            base,
            robot=robot,
            trajectory=traj,
            faults=faults,
            theta0=self.theta0,
            name=self.label,
            model=None,
        )
        cfg = cfg.with_overrides(
            controller=self.controller,
            solver=solver,
            iterations=iterations,
            estimator=self.estimator,
            detect=spec.detect,
            objective=self.objective,
        )
        if self.noise > 0:
            cfg = replace(cfg, sensors=replace(cfg.sensors, joint_noise=self.noise), seed=self.seed)
        return cfg


def start_poses(
    robot: DHRobot, spec: SweepSpec, subsets: list[tuple[int, ...]], task_dim: int = 3
) -> list[tuple[float, ...]]:
    """``spec.poses`` seeded random start poses, away from limits and singularities.

    A pose is kept when its position Jacobian, and that of the free joints of every
    fault subset, has a least singular value ≥ ``spec.min_sigma``. (The robot model is
    used here to design the experiment; the controller never sees it.)
    """
    rng = np.random.default_rng(spec.pose_seed)
    lo = np.array([lo + spec.pose_margin if math.isfinite(lo) else -math.pi for lo in robot.lower])
    hi = np.array([hi - spec.pose_margin if math.isfinite(hi) else math.pi for hi in robot.upper])
    if np.any(lo >= hi):
        raise ConfigError("sweep.pose_margin leaves no room inside the joint limits")
    free_sets = [np.array([j not in s for j in range(1, robot.n + 1)]) for s in subsets]
    poses: list[tuple[float, ...]] = []
    for _ in range(200 * spec.poses):
        q = rng.uniform(lo, hi)
        J = robot.jacobian(q)
        ok = True
        for free in free_sets:
            s = np.linalg.svd(J[:, free], compute_uv=False)
            if len(s) < task_dim or s[task_dim - 1] < spec.min_sigma:
                ok = False
                break
        if ok:
            poses.append(tuple(float(v) for v in q))
            if len(poses) == spec.poses:
                return poses
    raise ConfigError(
        f"sweep: found only {len(poses)} of {spec.poses} start poses with "
        f"min_sigma >= {spec.min_sigma}; lower sweep.min_sigma or the fault sizes"
    )


def episodes(spec: SweepSpec) -> list[Episode]:
    """Every episode of the campaign, in a fixed order."""
    base = spec.base_config()
    robots = list(spec.robots) or ["base"]
    out: list[Episode] = []
    for robot_name in robots:
        robot = base.robot if robot_name == "base" else make_robot(robot_name)
        joints = spec.fault_joints or tuple(range(1, robot.n + 1))
        for j in joints:
            if not 1 <= j <= robot.n:
                raise ConfigError(f"sweep.fault_joints: joint {j} is outside 1..{robot.n}")
        subsets = [
            s
            for size in range(spec.min_faults, spec.max_faults + 1)
            for s in itertools.combinations(joints, size)
        ]
        if not subsets:
            raise ConfigError("sweep: no fault subset (check min_faults/max_faults)")
        # subsets that leave the task impossible by rank are skipped when choosing poses
        # (they would make every pose singular) but still run, and fail, as episodes
        usable = [s for s in subsets if robot.n - len(s) >= 3]
        poses = start_poses(robot, spec, [s for s in usable if _rank_ok(robot, s)])
        trajs = range(len(spec.trajectories)) if spec.trajectories else [-1]
        for t, s, (p, q0), noise, ctrl, sol, est in itertools.product(
            trajs,
            subsets,
            enumerate(poses),
            spec.noise,
            spec.controllers,
            spec.solvers,
            spec.estimators,
        ):
            for obj in spec.objectives:
                ep = Episode(robot_name, t, s, p, q0, float(noise), ctrl, sol, est, 0, obj)
                ep = replace(ep, seed=_seed(spec.seed, ep.label))
                out.append(replace(ep, digest=_episode_digest(ep, base, spec)))
    return out


def _result_settings(spec: SweepSpec) -> dict[str, Any]:
    """Spec settings that change a row beyond the episode's config."""
    return {"success_rmse_mm": spec.success_rmse_mm}


def _episode_digest(ep: Episode, base: ScenarioConfig, spec: SweepSpec) -> str:
    """The hash of the resolved config of ``ep`` (or of its inputs, if it cannot be built)."""
    from dmfftc.scenario.dump import config_digest

    try:
        cfg = ep.config(base, spec)
    except ConfigError:  # e.g. too many locked joints: the episode runs, and fails, as a row
        fields_ = {k: v for k, v in dataclasses.asdict(ep).items() if k != "digest"}
        return config_digest(base, {"episode": fields_, **_result_settings(spec)})
    return config_digest(cfg, _result_settings(spec))


def spec_digest(spec: SweepSpec) -> dict[str, Any]:
    """What a campaign folder records of its spec: the settings and the base config's hash."""
    from dmfftc.scenario.dump import config_digest

    settings = json.loads(json.dumps(dataclasses.asdict(spec), default=str))
    if settings.get("oracle_effort") == "full":  # the default: folders from before it resume
        del settings["oracle_effort"]
    return {"spec": settings, "base_config": config_digest(spec.base_config())}


def _rank_ok(robot: DHRobot, subset: tuple[int, ...]) -> bool:
    """Whether the free joints can span the task at some pose (tried at a few)."""
    rng = np.random.default_rng(1)
    free = np.array([j not in subset for j in range(1, robot.n + 1)])
    for _ in range(5):
        J = robot.jacobian(rng.uniform(-math.pi, math.pi, robot.n))[:, free]
        s = np.linalg.svd(J, compute_uv=False)
        if len(s) >= 3 and s[2] > 1e-6:
            return True
    return False


def _seed(base: int, key: str) -> int:
    """A seed derived from the episode's key (stable across runs and machines)."""
    digest = hashlib.sha256(f"{base}:{key}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read a campaign file; every key is checked."""
    from dmfftc.scenario.loader import read_toml

    path = Path(path)
    data = read_toml(path, "sweep spec")
    allowed = [f.name for f in fields(SweepSpec)]
    for key in data:
        if key not in allowed:
            raise ConfigError(f"sweep spec: unknown key '{key}'; allowed: {', '.join(allowed)}")
    if isinstance(data.get("base"), str) and data["base"].endswith(".toml"):
        base = Path(str(data["base"]))
        data["base"] = str(base if base.is_absolute() else path.parent / base)
    spec = SweepSpec(**data)
    spec.base_config()  # the base scenario exists and is valid
    return spec
