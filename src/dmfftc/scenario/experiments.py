"""The paper's hardware experiments, Sec. VII, as named scenarios on dm-control's Jaco.

Both experiments run on MuJoCo with the Kinova Jaco arm shipped by dm-control
(``PlantConfig(kind="mujoco", model="dm-control-jaco")``) holding a pen of
:data:`PEN_LENGTH` = 0.13 m, the paper's pen hand (its Jaco2 table has D6 = 0.13 m).

* **Angles.** The printed θ(0) of Sec. VII are Kinova's *physical* actuator angles Q:
  Sec. VII-A's pose is the simulations' θ(0) mapped through kinova-ros's
  ``θ = s ⊙ Q + o`` on five joints exactly (docs/mujoco.md). The dm-control model's
  joint coordinates *are* Q, so the printed numbers are used as they are, and the
  controller gets the limits in the same coordinates: ``robot =``
  :func:`~dmfftc.plant.mjcf.dm_control_jaco_robot` ``(PEN_LENGTH)`` (the model-free
  controller only reads the joint and speed limits from it).
* **Sec. VII-A, drawing** (``paper-exp-drawing``, ``-3``, ``-35``): T_d = 20 s,
  φ = 1 ms, μ1 = μ2 = 100, Eq. (67) with r = 0.03 m, ideal sensors, DS-I; healthy,
  θ3 locked, θ3 and θ5 locked from the start.
* **Sec. VII-B, accuracy** (``paper-exp-accuracy``): T_d = 300 s, φ = 0.1 s, Eq. (68)
  with r = 0.025 m, θ4 locked from 100 s and θ5 from 200 s, the end-effector seen by a
  10 Hz camera with 0.2 mm noise and one sample of latency. The paper gives no gains
  for this loop; the choices below are explained in docs/experiments.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from dmfftc.faults import Fault
from dmfftc.plant.mjcf import (
    PAPER_EXPERIMENT_THETA0_A,
    PAPER_EXPERIMENT_THETA0_B,
    dm_control_jaco_robot,
)
from dmfftc.scenario.config import (
    ControllerConfig,
    EstimatorConfig,
    PlantConfig,
    ScenarioConfig,
)
from dmfftc.sensors import SensorConfig
from dmfftc.trajectory import Paper67, Paper68

__all__ = [
    "ACCURACY_BABBLE_STEP",
    "ACCURACY_FILTER_TAU",
    "ACCURACY_FORGETTING",
    "ACCURACY_MU1",
    "ACCURACY_SENSORS",
    "ACCURACY_TIMESTEP",
    "EXPERIMENT_SCENARIOS",
    "PEN_LENGTH",
    "paper_exp_accuracy",
    "paper_exp_drawing",
    "paper_exp_drawing_3",
    "paper_exp_drawing_35",
]

#: The pen beyond the Jaco's wrist site [m]: the paper's pen hand, D6 = 0.13 m.
PEN_LENGTH = 0.13

#: Sec. VII-B's camera: 10 Hz, σ = 0.2 mm per coordinate, one sample (0.1 s) late.
ACCURACY_SENSORS = SensorConfig(position_noise=2e-4, camera_rate=10.0, camera_latency_samples=1)
#: Tracking gain μ1 [1/s] of the 0.1 s loop: μ1 φ = 0.5. The fused filter replays the
#: late frame (Eq. (F6)), so its posterior is the position *now* and the loop it closes is
#: first order, ``e_{k+1} = (1 − μ1φ) e_k`` plus the filter's error: a larger gain leaves
#: less of the per-gap execution error (the servos miss ~1 % of each commanded move)
#: and of the ``φ ṙ_d`` discretisation to accumulate, and the error left is about the
#: posterior's own (docs/experiments.md; seed 0, μ1 = 3 / 5 / 7 → 0.0958 / 0.0928 / 0.0918 mm,
#: ``python benchmarks/tuning.py accuracy --only mu1``;
#: seeds 0–9 median 0.092, max 0.095 against 0.104 / 0.107 at μ1 = 1, which tracked 0.7
#: of the frame instead). Were the latency not compensated
#: (``--estimator rls``), the delayed loop ``z² − z + μ1φ`` is still stable (|z| = 0.71).
ACCURACY_MU1 = 5.0
#: RLS forgetting factor λ: memory φ / (1 − λ) = 2 s at φ = 0.1 s.
ACCURACY_FORGETTING = 0.95
#: Jacobian drift of the fused filter along the motion [m/rad^1.5] at φ = 0.1 s (not in
#: the paper; with the Hessian state the Jacobian needs little walk of its own: seed 0,
#: ``drift`` 0.0003 / 0.001 / 0.003 → 0.093 mm each, ``python benchmarks/tuning.py
#: accuracy``; the rate state D = dJ/dt hurts at this gap, so it is off).
ACCURACY_DRIFT = 0.001
#: The fused filter's settings beyond the sensors (none of them in the paper; measured on
#: seed 0 at μ1 = 5, RMSE mm, ``python benchmarks/tuning.py accuracy``): the symmetric
#: Hessian state ``H = ∂J/∂θ`` (``hessian`` 0.01 / 0.03 / 0.1 → 0.096 / 0.093 / 0.098), so
#: that J follows the arm's curvature instead of a random walk; the controller tracks the
#: posterior (``track = "filter"``: with μ1φ = 0.5 the loop no longer averages white frame
#: noise itself); a looser ``p0`` = 1e-4 (m/rad)² than the babbling's; the Jacobian
#: variance capped at ``p_max`` = 0.01.
ACCURACY_FUSED = {
    "drift": ACCURACY_DRIFT,
    "drift_rate": 0.0,
    "track": "filter",
    "p_max": 0.01,
    "hessian": 0.03,
    "p_hessian": 0.02,
    "p0": 1e-4,
}
#: Prefilter time constant [s] of the estimator's inputs (two stages; for ``rls``).
ACCURACY_FILTER_TAU = 0.3
#: Motor-babbling probe [rad], central differences. Each probe is spread over
#: several 0.1 s gaps by the speed limits, so the one-sample-late camera still sees
#: most of it (J0 ≈ (1 − 1/g) J for g gaps); 1 mrad probes would show only noise.
ACCURACY_BABBLE_STEP = 0.2
#: MuJoCo physics step [s] of the accuracy run (100 substeps per 0.1 s gap).
ACCURACY_TIMESTEP = 1e-3


def _drawing(name: str, description: str, locked: tuple[int, ...] = ()) -> ScenarioConfig:
    """Sec. VII-A on dm-control's Jaco with the pen, joints ``locked`` (1-based) from t = 0."""
    return ScenarioConfig(
        name=name,
        robot=dm_control_jaco_robot(PEN_LENGTH),
        theta0=PAPER_EXPERIMENT_THETA0_A,
        trajectory=Paper67(r=0.03, T_d=20.0),
        faults=(Fault("lock", locked),) if locked else (),
        controller=ControllerConfig(mu1=100.0),
        estimator=EstimatorConfig(kind="ds1", mu2=100.0),
        dt=1e-3,
        duration=20.0,
        description=description,
        plant=PlantConfig(kind="mujoco", model="dm-control-jaco", tool_length=PEN_LENGTH),
    )


def paper_exp_drawing() -> ScenarioConfig:
    """Sec. VII-A, Fig. 11(a)-(d): the drawing task with all joints healthy."""
    return _drawing("paper-exp-drawing", "Sec. VII-A: drawing on dm-control's Jaco, no fault")


def paper_exp_drawing_3() -> ScenarioConfig:
    """Sec. VII-A, Fig. 11(e)-(h): the drawing task with θ3 locked from the start."""
    return _drawing("paper-exp-drawing-3", "Sec. VII-A: drawing, θ3 locked", (3,))


def paper_exp_drawing_35() -> ScenarioConfig:
    """Sec. VII-A, Fig. 11(i)-(l): the drawing task with θ3 and θ5 locked from the start."""
    return _drawing("paper-exp-drawing-35", "Sec. VII-A: drawing, θ3 and θ5 locked", (3, 5))


def paper_exp_accuracy() -> ScenarioConfig:
    """Sec. VII-B: 300 s of Eq. (68) at φ = 0.1 s behind a slow, noisy, late camera.

    θ4 locks at 100 s and θ5 at 200 s (paper RMSE 0.9 mm, measured by its camera;
    here ``Result.r_e`` is the true pen tip). Estimator: ``fused`` (the camera frames
    and the encoders in one Kalman filter, the one-frame latency replayed); before it,
    recursive least squares (λ = 0.95) behind a 0.3 s prefilter gave 0.36 mm. The
    controller tracks the filter's posterior with μ1 φ = 0.5 (:data:`ACCURACY_MU1`).
    DS-I/DS-II difference the camera noise twice and lose the path. ``mu2`` is unused
    by ``fused`` (κ = μ2 φ = 0.5 if ds1/ds2 is chosen).
    """
    inf = math.inf
    return ScenarioConfig(
        name="paper-exp-accuracy",
        robot=dm_control_jaco_robot(PEN_LENGTH),
        theta0=PAPER_EXPERIMENT_THETA0_B,
        trajectory=Paper68(r=0.025, T_d=300.0),
        faults=(Fault("lock", (4,), 100.0, inf), Fault("lock", (5,), 200.0, inf)),
        controller=ControllerConfig(mu1=ACCURACY_MU1),
        estimator=EstimatorConfig(
            kind="fused",
            mu2=5.0,
            params=ACCURACY_FUSED,
            babble_step=ACCURACY_BABBLE_STEP,
            babble_scheme="central",
        ),
        dt=0.1,
        duration=300.0,
        description="Sec. VII-B: 10 Hz camera, θ4 locked from 100 s, θ5 from 200 s",
        paper_rmse_mm=0.9,
        plant=PlantConfig(
            kind="mujoco",
            model="dm-control-jaco",
            tool_length=PEN_LENGTH,
            timestep=ACCURACY_TIMESTEP,
        ),
        sensors=ACCURACY_SENSORS,
    )


EXPERIMENT_SCENARIOS: dict[str, Callable[[], ScenarioConfig]] = {
    "paper-exp-drawing": paper_exp_drawing,
    "paper-exp-drawing-3": paper_exp_drawing_3,
    "paper-exp-drawing-35": paper_exp_drawing_35,
    "paper-exp-accuracy": paper_exp_accuracy,
}
"""The Sec. VII scenarios by name (to be merged into the scenario registry)."""
