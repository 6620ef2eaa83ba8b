"""Sensors as on hardware, for any plant: noisy encoders and a slow, late camera.

:class:`SensedPlant` wraps a :class:`~dmfftc.plant.base.Plant` and is a plant
itself, so the controller (and motor babbling) see only what real sensors give:

* **joint encoders**: the true joint angles plus fresh Gaussian noise of standard
  deviation ``joint_noise`` σ_θ [rad] on every joint at every control step;
* **a camera** for the end-effector position: a new sample only every
  ``1 / camera_rate`` seconds (``camera_rate = None``: at every control step),
  taken at the first control instant at or after its nominal time, with Gaussian
  noise σ_r = ``position_noise`` [m] on each coordinate; between samples the last
  delivered sample is held. A sample is delivered ``camera_latency`` seconds
  after it was taken, or ``camera_latency_samples`` camera samples later.

Before the first delayed sample arrives the camera reports the start pose (the
robot stood still at ``θ0`` before :meth:`SensedPlant.reset`). Noise comes from
``numpy.random.Generator`` streams seeded by ``seed``; :meth:`SensedPlant.reset`
re-seeds them, so every run of the same plant and config sees the same noise.
The encoder and camera streams are independent: changing the camera rate does
not change the encoder noise.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from pydantic.dataclasses import dataclass

from dmfftc.errors import ConfigError
from dmfftc.plant.base import Measurement, Plant
from dmfftc.validation import STRICT, NonNegative, NonNegativeInt, Positive, config_errors

__all__ = ["SensedPlant", "SensorConfig"]

_TIME_TOL = 1e-9  # [s] slack for comparing accumulated control times


@config_errors("sensors")
@dataclass(frozen=True, config=STRICT)
class SensorConfig:
    """What the robot's sensors deliver (frozen, validated; all zero = ideal sensors).

    Args:
        joint_noise: encoder noise σ_θ [rad] (standard deviation, every joint).
        position_noise: camera noise σ_r [m] (standard deviation, each coordinate).
        camera_rate: camera frame rate [Hz]; ``None``: a sample at every control step.
        camera_latency: delay [s] from taking a camera sample to delivering it.
        camera_latency_samples: delay in camera samples (instead of seconds);
            at most one of the two latencies may be non-zero.
    """

    joint_noise: NonNegative = 0.0
    position_noise: NonNegative = 0.0
    camera_rate: Positive | None = None
    camera_latency: NonNegative = 0.0
    camera_latency_samples: NonNegativeInt = 0

    def __post_init__(self) -> None:
        k = self.camera_latency_samples
        if k > 0 and self.camera_latency > 0:
            raise ConfigError(
                "sensors: give camera_latency [s] or camera_latency_samples, not both"
            )

    @property
    def ideal(self) -> bool:
        """True when the sensors return the plant's values unchanged."""
        return (
            self.joint_noise == 0
            and self.position_noise == 0
            and self.camera_rate is None
            and self.camera_latency == 0
            and self.camera_latency_samples == 0
        )


class SensedPlant(Plant):
    """A plant seen through :class:`SensorConfig` sensors (itself a :class:`Plant`).

    Args:
        plant: the plant whose true measurements are sensed.
        config: the sensors.
        seed: seed of the noise streams (re-applied at every reset).

    Attributes:
        plant: the wrapped plant.
        config: the sensors.
        true_measurement: the wrapped plant's last (true) measurement.
        time: control time since the last reset [s].
    """

    def __init__(self, plant: Plant, config: SensorConfig | None = None, seed: int = 0) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ConfigError(f"sensors.seed must be an integer, got {seed!r}")
        self.plant = plant
        self.config = config if config is not None else SensorConfig()
        self.seed = int(seed)
        self.time = 0.0
        self.true_measurement: Measurement | None = None
        self._rng_joint, self._rng_camera = self._streams()
        self._held = np.zeros(plant.task_dim)
        self._held_t = 0.0
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._next_sample = 0  # index j of the next nominal camera time j / rate

    def _streams(self) -> tuple[np.random.Generator, np.random.Generator]:
        a, b = np.random.SeedSequence(self.seed).spawn(2)
        return np.random.default_rng(a), np.random.default_rng(b)

    @property
    def n_joints(self) -> int:
        return self.plant.n_joints

    @property
    def task_dim(self) -> int:
        return self.plant.task_dim

    def set_faults(
        self, locked: np.ndarray, speed_limit: np.ndarray, effectiveness: np.ndarray | None = None
    ) -> None:
        self.plant.set_faults(locked, speed_limit, effectiveness)

    # ------------------------------------------------------------------ sensing
    def _encoders(self, theta: np.ndarray) -> np.ndarray:
        s = self.config.joint_noise
        if s == 0:
            return theta.copy()
        return theta + s * self._rng_joint.standard_normal(theta.shape)

    def _camera_sample(self, position: np.ndarray) -> np.ndarray:
        s = self.config.position_noise
        if s == 0:
            return position.copy()
        return position + s * self._rng_camera.standard_normal(position.shape)

    def _camera_due(self) -> bool:
        rate = self.config.camera_rate
        return rate is None or self.time >= self._next_sample / rate - _TIME_TOL

    def _take_sample(self, position: np.ndarray) -> None:
        """Record a camera sample of ``position`` at the current time."""
        rate = self.config.camera_rate
        self._pending.append((self.time, self._camera_sample(position)))
        if rate is not None:
            self._next_sample = math.floor((self.time + _TIME_TOL) * rate) + 1

    def _deliver(self) -> None:
        """Move the samples whose latency has passed to the held output."""
        k = self.config.camera_latency_samples
        if k > 0:
            while len(self._pending) > k:
                self._held_t, self._held = self._pending.popleft()
            return
        latency = self.config.camera_latency
        while self._pending and self._pending[0][0] + latency <= self.time + _TIME_TOL:
            self._held_t, self._held = self._pending.popleft()

    def _sense(self, true: Measurement) -> Measurement:
        self.true_measurement = true
        if self._camera_due():
            self._take_sample(true.position)
        self._deliver()
        return Measurement(
            self._encoders(true.theta), self._held.copy(), t=self.time, position_t=self._held_t
        )

    # ------------------------------------------------------------------ Plant
    def reset(self, theta0: np.ndarray) -> Measurement:
        true = self.plant.reset(theta0)
        self._rng_joint, self._rng_camera = self._streams()
        self.time = 0.0
        self._next_sample = 0
        self._pending.clear()
        # the robot stood still at θ0 before: a start-pose sample is already delivered
        self._held = self._camera_sample(true.position)
        self._held_t = 0.0  # the pose of any instant before the reset
        k = self.config.camera_latency_samples
        for _ in range(k):  # and k older ones are in the pipeline
            self._pending.append((0.0, self._held.copy()))
        return self._sense(true)

    def step(self, command: np.ndarray, dt: float) -> Measurement:
        true = self.plant.step(command, dt)
        self.time += dt
        return self._sense(true)
