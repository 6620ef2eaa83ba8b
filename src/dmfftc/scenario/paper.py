"""The paper's simulations, Sec. VI-A to VI-G, as named scenarios.

Settings (Sec. VI-A): Kinova Jaco2, T_d = 20 s, φ = 1 ms,
θ(0) = [1.596, 2.341, 3.045, −2.498, −1.131, 0.77] rad, μ1 = μ2 = 100, Eq. (67)
with r = 0.03 m; Sec. VI-E and VI-G use Eq. (68), T_d = 30 s, μ1 = μ2 = 200.
The interpretation choices are listed in docs/paper.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from dmfftc.faults import Fault
from dmfftc.robot import DHRobot, jaco2
from dmfftc.scenario.config import (
    ControllerConfig,
    EstimatorConfig,
    ObserverConfig,
    ScenarioConfig,
)
from dmfftc.trajectory import Paper67, Paper68, Trajectory

__all__ = [
    "PAPER_D_BIAS",
    "PAPER_F_SPEED_LIMIT",
    "PAPER_SCENARIOS",
    "PAPER_THETA0",
    "biased_jaco2",
]

#: θ(0) of the simulations [rad] (Sec. VI-A).
PAPER_THETA0 = (1.596, 2.341, 3.045, -2.498, -1.131, 0.77)

#: θ3's speed limit in ``paper-F`` [rad/s]. The text ("maintained at 10 rad") is
#: garbled; the healthy run peaks at about 0.2 rad/s (Fig. 8a), so the limit is half that.
PAPER_F_SPEED_LIMIT = 0.1

inf = math.inf


def _base(
    name: str,
    description: str,
    *,
    faults: tuple[Fault, ...] = (),
    eq: int = 67,
    paper_rmse: float | None = None,
) -> ScenarioConfig:
    traj: Trajectory
    if eq == 67:
        traj, mu, T = Paper67(r=0.03, T_d=20.0), 100.0, 20.0
    else:
        traj, mu, T = Paper68(r=0.03, T_d=30.0, anchor="start"), 200.0, 30.0
    return ScenarioConfig(
        name=name,
        robot=jaco2(),
        theta0=PAPER_THETA0,
        trajectory=traj,
        faults=faults,
        controller=ControllerConfig(mu1=mu),
        estimator=EstimatorConfig(mu2=mu),
        dt=1e-3,
        duration=T,
        description=description,
        paper_rmse_mm=paper_rmse,
    )


def paper_a() -> ScenarioConfig:
    """Sec. VI-A: all joints healthy (paper RMSE 0.0001 mm)."""
    return _base("paper-A", "Sec. VI-A: Jaco2, Eq. (67), no fault", paper_rmse=0.0001)


def paper_b() -> ScenarioConfig:
    """Sec. VI-B: θ3 locked for the whole task (paper RMSE 0.0002 mm)."""
    return _base(
        "paper-B", "Sec. VI-B: θ3 locked", faults=(Fault("lock", (3,)),), paper_rmse=0.0002
    )


def paper_c() -> ScenarioConfig:
    """Sec. VI-C: θ3 and θ5 locked (paper RMSE 0.0003 mm)."""
    return _base(
        "paper-C", "Sec. VI-C: θ3 and θ5 locked", faults=(Fault("lock", (3, 5)),), paper_rmse=0.0003
    )


def paper_e() -> ScenarioConfig:
    """Sec. VI-E: healthy on [0, 10) s, θ3 locked on [10, 20) s, θ4 and θ5 from 20 s."""
    faults = (Fault("lock", (3,), 10.0, 20.0), Fault("lock", (4, 5), 20.0, inf))
    return _base(
        "paper-E",
        "Sec. VI-E: normal-faulty transitions, Eq. (68)",
        faults=faults,
        eq=68,
        paper_rmse=0.0001,
    )


def paper_f() -> ScenarioConfig:
    """Sec. VI-F: θ3 speed-limited to 0.1 rad/s, then locked from 15 s."""
    faults = (
        Fault("degrade", (3,), 0.0, 15.0, speed_limit=PAPER_F_SPEED_LIMIT),
        Fault("lock", (3,), 15.0, inf),
    )
    return _base(
        "paper-F",
        f"Sec. VI-F: θ3 limited to {PAPER_F_SPEED_LIMIT} rad/s, locked from 15 s",
        faults=faults,
        paper_rmse=0.0002,
    )


def paper_g() -> ScenarioConfig:
    """Sec. VI-G: θ3 locked on (8, 12) s, then θ3 healthy and θ4 locked (Eq. (68))."""
    faults = (Fault("lock", (3,), 8.0, 12.0), Fault("lock", (4,), 12.0, inf))
    return _base("paper-G", "Sec. VI-G: transition far from the rest state", faults=faults, eq=68)


#: The model error of Sec. VI-D: α4 + Δν [rad] and d6 + Δν [m] with Δν = 0.008.
PAPER_D_BIAS = 0.008


def biased_jaco2() -> DHRobot:
    """The Jaco2 table with the Sec. VI-D bias, as given to the model-based controller."""
    robot = jaco2()
    alpha = list(robot.alpha)
    d = list(robot.d)
    alpha[3] += PAPER_D_BIAS
    d[5] += PAPER_D_BIAS
    return robot.with_changes(name="jaco2-biased", alpha=tuple(alpha), d=tuple(d))


def _paper_d(name: str, joints: tuple[int, ...], paper_rmse: float | None) -> ScenarioConfig:
    locked = " and ".join(f"θ{j}" for j in joints)
    cfg = _base(
        name,
        f"Sec. VI-D: model-based QP on a biased model, {locked} locked",
        faults=(Fault("lock", joints),),
        paper_rmse=paper_rmse,
    )
    return replace(
        cfg, model=biased_jaco2(), controller=replace(cfg.controller, kind="model-based")
    )


def paper_d() -> ScenarioConfig:
    """Sec. VI-D, Fig. 5b: the model-based scheme with a biased model, θ3 locked (0.0984 mm)."""
    return _paper_d("paper-D", (3,), 0.0984)


def paper_d2() -> ScenarioConfig:
    """Sec. VI-D, Fig. 6b: as paper-D with θ3 and θ5 locked (the paper gives no number)."""
    return _paper_d("paper-D2", (3, 5), None)


def paper_h() -> ScenarioConfig:
    """Sec. VI-H: Eq. (67) with r = 0.02 m; θ3 fails at 12 s and the controller is not
    told: the observer (μ3 = 100, k1 = 200, k2 = 100) must find it (paper: within
    0.023 s, RMSE 0.0004 mm)."""
    cfg = _base(
        "paper-H",
        "Sec. VI-H: θ3 fails at 12 s, found by the observer",
        faults=(Fault("lock", (3,), 12.0),),
        paper_rmse=0.0004,
    )
    return replace(
        cfg,
        trajectory=Paper67(r=0.02, T_d=20.0),
        detect=True,
        observer=ObserverConfig(mu3=100.0, k1=200.0, k2=100.0),
    )


PAPER_SCENARIOS: dict[str, Callable[[], ScenarioConfig]] = {
    "paper-A": paper_a,
    "paper-B": paper_b,
    "paper-C": paper_c,
    "paper-D": paper_d,
    "paper-D2": paper_d2,
    "paper-E": paper_e,
    "paper-F": paper_f,
    "paper-G": paper_g,
    "paper-H": paper_h,
}
