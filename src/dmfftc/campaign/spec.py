"""Campaign specifications (``dmfftc sweep SPEC.toml``) and their episodes."""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.faults import Fault
from dmfftc.robot import DHRobot, make_robot
from dmfftc.scenario import load_scenario
from dmfftc.scenario.config import CONTROLLER_KINDS, ScenarioConfig
from dmfftc.trajectory import trajectory_from_config

__all__ = ["Episode", "SweepSpec", "episodes", "load_sweep_spec", "start_poses"]


def _tuple(v: Any, name: str) -> tuple[Any, ...]:
    if isinstance(v, str) or not isinstance(v, list | tuple):
        raise ConfigError(f"sweep.{name} must be a list, got {v!r}")
    if not v:
        raise ConfigError(f"sweep.{name} must not be empty")
    return tuple(v)


@dataclass(frozen=True)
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
    """

    name: str = "sweep"
    base: str = "paper-A"
    duration: float | None = None
    robots: tuple[str, ...] = ()
    trajectories: tuple[Mapping[str, Any], ...] = ()
    min_faults: int = 1
    max_faults: int = 2
    fault_joints: tuple[int, ...] = ()
    fault_kind: str = "lock"
    fault_start: float = 0.0
    poses: int = 50
    pose_seed: int = 0
    pose_margin: float = 0.2
    min_sigma: float = 0.01
    noise: tuple[float, ...] = (0.0,)
    controllers: tuple[str, ...] = ("model-free",)
    solvers: tuple[str, ...] = ("exact",)
    estimators: tuple[str, ...] = ("ds1",)
    success_rmse_mm: float = 0.01
    seed: int = 0
    detect: bool = False
    objectives: tuple[str, ...] = ("min-norm",)
    reference: bool = False
    oracle: bool = False

    def __post_init__(self) -> None:
        _check_coverage_keys(self)
        for name in ("robots", "trajectories", "fault_joints"):
            v = getattr(self, name)
            object.__setattr__(self, name, tuple(v) if v else ())
        for name in ("noise", "controllers", "solvers", "estimators"):
            object.__setattr__(self, name, _tuple(getattr(self, name), name))
        for name in ("min_faults", "max_faults", "poses", "pose_seed", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"sweep.{name} must be an integer >= 0, got {v!r}")
        if not isinstance(self.detect, bool):
            raise ConfigError(f"sweep.detect must be true or false, got {self.detect!r}")
        if self.poses < 1:
            raise ConfigError("sweep.poses must be >= 1")
        if self.min_faults > self.max_faults:
            raise ConfigError(
                f"sweep.min_faults ({self.min_faults}) must be <= max_faults ({self.max_faults})"
            )
        if self.fault_kind != "lock":
            raise ConfigError(f"sweep.fault_kind must be 'lock', got {self.fault_kind!r}")
        for name in ("fault_start", "pose_margin", "min_sigma", "success_rmse_mm"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"sweep.{name} must be a finite number >= 0, got {v}")
            object.__setattr__(self, name, v)
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"sweep.duration must be > 0 [s], got {self.duration}")
        for v in self.noise:
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"sweep.noise entries must be numbers >= 0 [rad], got {v!r}")
        for c in self.controllers:
            if c not in CONTROLLER_KINDS:
                raise ConfigError(
                    f"sweep.controllers: '{c}' is unknown; valid: {', '.join(CONTROLLER_KINDS)}"
                )

    def base_config(self) -> ScenarioConfig:
        """The scenario the episodes are built from."""
        cfg = load_scenario(self.base)
        return cfg if self.duration is None else cfg.with_overrides(duration=self.duration)


def _check_coverage_keys(spec: SweepSpec) -> None:
    """Validate ``objectives``, ``reference`` and ``oracle`` (issue 14's keys)."""
    from dmfftc.objective import objective_names

    object.__setattr__(spec, "objectives", _tuple(spec.objectives, "objectives"))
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

    @property
    def key(self) -> str:
        """A stable identifier: the same inputs give the same key in every run."""
        faults = "+".join(str(j) for j in self.faults) or "none"
        return (
            f"{self.robot}|t{self.trajectory}|f{faults}|p{self.pose}|n{self.noise:g}|"
            f"{self.controller}|{self.solver}|{self.estimator}"
        ) + ("" if self.objective == "min-norm" else f"|{self.objective}")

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
            name=self.key,
            model=None,
        )
        return cfg.with_overrides(
            controller=self.controller,
            solver=solver,
            iterations=iterations,
            estimator=self.estimator,
            detect=spec.detect,
            objective=self.objective,
        )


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
                out.append(replace(ep, seed=_seed(spec.seed, ep.key)))
    return out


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
    import hashlib

    digest = hashlib.sha256(f"{base}:{key}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read a campaign file; every key is checked."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read sweep spec {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    allowed = [f.name for f in fields(SweepSpec)]
    for key in data:
        if key not in allowed:
            raise ConfigError(f"sweep spec: unknown key '{key}'; allowed: {', '.join(allowed)}")
    if "base" in data and str(data["base"]).endswith(".toml"):
        base = Path(str(data["base"]))
        data["base"] = str(base if base.is_absolute() else path.parent / base)
    try:
        return SweepSpec(**data)
    except TypeError as exc:
        raise ConfigError(f"{path}: {exc}") from None
