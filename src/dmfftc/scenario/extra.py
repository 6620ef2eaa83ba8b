"""Scenarios beyond the paper: other robots and tasks."""

from __future__ import annotations

from collections.abc import Callable

from dmfftc.faults import Fault
from dmfftc.robot import iiwa14
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.task import PoseTrajectory
from dmfftc.trajectory import Circle

__all__ = ["EXTRA_SCENARIOS"]


def iiwa_pose() -> ScenarioConfig:
    """KUKA iiwa 14 (7 joints) tracks a full pose (m = 6) with θ3 locked, model-free.

    A 3 cm circle while the orientation rocks by 0.1 rad and 0.05 rad about two axes;
    with θ3 locked the six free joints exactly match the six task coordinates.
    """
    return ScenarioConfig(
        name="iiwa-pose",
        robot=iiwa14(),
        theta0=(0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2),
        trajectory=PoseTrajectory(
            path=Circle(radius=0.03, period=10.0), amplitude=(0.1, 0.05, 0.0), period=10.0
        ),
        task="pose",
        faults=(Fault("lock", (3,)),),
        duration=10.0,
        description="KUKA iiwa 14, full pose (m = 6), θ3 locked",
    )


EXTRA_SCENARIOS: dict[str, Callable[[], ScenarioConfig]] = {"iiwa-pose": iiwa_pose}
