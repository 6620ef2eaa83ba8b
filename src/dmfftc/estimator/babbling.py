"""Motor babbling: the initial Jacobian ``J0`` from small probing moves (Sec. IV-B).

Each joint i in turn is moved by a small ``Δθ_i`` and back, and the measured
end-effector displacement gives column i: ``J0[:, i] = Δr_e / Δθ_i`` (the paper's forward
difference; ``central`` uses ±Δθ). The moves go through the robot like any command (so
they respect the joint-speed limits and work on a real robot) and use only measurements.

:class:`Babbling` is the schedule as a state machine: it emits one command per sampling
gap and takes the measurement that answers it, so it runs inside any loop (the streaming
:class:`dmfftc.Controller` in its ``babbling`` state); :func:`motor_babbling` drives it on a
:class:`~dmfftc.plant.base.Plant`. When sensor noise is declared, ``samples > 1`` averages
that many samples at each probe pose (the robot holds still for ``samples − 1`` gaps), which
divides the noise of each column by √samples.
"""

from __future__ import annotations

import math
from collections.abc import Generator

import numpy as np

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.plant.base import Measurement, Plant

__all__ = ["Babbling", "babble_samples", "motor_babbling"]

_Program = Generator[np.ndarray, Measurement, None]


def babble_samples(
    samples: int, joint_noise: float, position_noise: float, fresh_samples: bool = True
) -> int:
    """Samples averaged per probe pose: ``samples`` if ≥ 1, else automatic.

    Automatic: 10 when noise is declared and every sample is a fresh one, else 1 (ideal
    sensors, or a slow camera that holds its frame: averaging a held frame gains nothing).
    """
    if samples >= 1:
        return samples
    return 10 if (joint_noise > 0 or position_noise > 0) and fresh_samples else 1


class Babbling:
    """The probe schedule and the ``J0`` it learns (Sec. IV-B).

    Args:
        n_joints, task_dim: n and m.
        dt: sampling gap φ [s] of the probing commands.
        step: probe size Δθ [rad].
        velocity_limit: joint-speed limits [rad/s]; a probe is spread over as many gaps as
            needed to stay below 0.9 of them.
        scheme: ``"forward"`` (the paper's ``Δr_e/Δθ``) or ``"central"`` (second order).
        samples: measurements averaged at each probe pose (1: the paper's single sample).

    Use: ``cmd = b.begin(start)``; then, while ``cmd is not None``, apply ``cmd`` for one gap
    and call ``cmd = b.send(measurement)``. Then :attr:`J0` holds the estimate.
    """

    def __init__(
        self,
        n_joints: int,
        task_dim: int,
        dt: float,
        step: float = 1e-3,
        velocity_limit: np.ndarray | None = None,
        scheme: str = "forward",
        samples: int = 1,
    ) -> None:
        if not (math.isfinite(step) and step > 0):
            raise ConfigError(f"estimator.babble_step must be > 0 [rad], got {step}")
        if scheme not in ("forward", "central"):
            raise ConfigError(
                f"estimator.babble_scheme must be 'forward' or 'central', got '{scheme}'"
            )
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ConfigError(f"estimator.babble_samples must be an integer >= 1, got {samples!r}")
        self.n, self.m, self.dt, self.step = n_joints, task_dim, float(dt), float(step)
        self.vmax = (
            np.full(n_joints, math.inf)
            if velocity_limit is None
            else np.asarray(velocity_limit, float)
        )
        self.scheme = scheme
        self.samples = samples
        self.J0 = np.zeros((task_dim, n_joints))
        self.done = False
        self.retries = 0
        self.doubted: list[int] = []  # joints whose probe stayed doubted (0-based)
        self.still: list[int] = []  # joints that did not move when probed (0-based)
        self._doubt = False
        self._program: _Program | None = None

    def steps(self) -> int:
        """Number of commands (sampling gaps) the schedule emits."""
        moves = (1.0, -1.0) if self.scheme == "forward" else (1.0, -2.0, 1.0)
        hold = self.samples - 1
        total = hold  # the start pose
        for i in range(self.n):
            for k, f in enumerate(moves):
                total += self._gaps(i, f * self.step)
                if k < len(moves) - 1:
                    total += hold
        return total

    def _gaps(self, i: int, delta: float) -> int:
        v = self.vmax[i]
        return max(1, math.ceil(abs(delta) / (0.9 * v * self.dt))) if math.isfinite(v) else 1

    def begin(self, start: Measurement) -> np.ndarray | None:
        """Start at ``start`` (the measurement at the start pose); the first command."""
        self._program = self._run(start)
        self.done = False
        self.retries = 0
        self.doubted = []
        self.still = []
        return self._advance(None)

    def send(self, measurement: Measurement) -> np.ndarray | None:
        """The answer to the last command; the next command, or ``None`` when done."""
        if self._program is None:
            raise RuntimeError("Babbling.send before begin")
        return self._advance(measurement)

    def uncertain(self) -> None:
        """The command of the gap now running may not have been applied as sent.

        (A bridge's late command: :meth:`dmfftc.Controller.command_uncertain`.) The probe
        under way is measured again from a fresh start pose, at most ``MAX_RETRIES``
        times per joint: a late probe or return move would otherwise leave the arm off the
        pose the next probes are measured from, and spoil their columns of ``J0``.
        """
        self._doubt = True

    def _advance(self, measurement: Measurement | None) -> np.ndarray | None:
        assert self._program is not None
        try:
            if measurement is None:
                return next(self._program)
            return self._program.send(measurement)
        except StopIteration:
            self.done = True
            return None

    def _settle(self, last: Measurement) -> Generator[np.ndarray, Measurement, tuple]:
        """Hold still for ``samples − 1`` gaps; the mean (θ, r) at this pose.

        A slow or late camera answers with a frame taken before the arm got here (its
        ``position_t`` is older than the joint sample's ``t``): hold still until a frame
        taken at or after ``last.t`` arrives (at most ``MAX_FRAME_WAIT`` [s]), so each
        probe's Δr_e belongs to its Δθ.
        """
        if last.position_t is not None and last.t is not None:
            arrived = float(last.t)
            zero = np.zeros(self.n)
            waited = 0
            while (
                last.position_t is not None
                and last.position_t < arrived - 1e-9
                and waited * self.dt < MAX_FRAME_WAIT
            ):
                last = yield zero
                waited += 1
        if self.samples == 1:
            return last.theta, last.position
        theta = last.theta.astype(float)
        r = last.position.astype(float)
        zero = np.zeros(self.n)
        for _ in range(self.samples - 1):
            meas = yield zero
            theta = theta + meas.theta
            r = r + meas.position
        return theta / self.samples, r / self.samples

    def _move(self, i: int, delta: float) -> Generator[np.ndarray, Measurement, Measurement]:
        gaps = self._gaps(i, delta)
        cmd = np.zeros(self.n)
        cmd[i] = delta / (gaps * self.dt)
        meas: Measurement | None = None
        for _ in range(gaps):
            meas = yield cmd
        assert meas is not None
        return meas

    def _run(self, start: Measurement) -> _Program:
        q0, r0 = yield from self._settle(start)
        for i in range(self.n):
            self._doubt = False
            yield from self._probe(i, q0, r0)
            tries = 0
            while self._doubt and tries < MAX_RETRIES:  # uncertain(): measure it again
                tries += 1
                self.retries += 1
                self._doubt = False
                last = yield np.zeros(self.n)  # one still gap, then the new start pose
                q0, r0 = yield from self._settle(last)
                yield from self._probe(i, q0, r0)
            if self._doubt:
                self.doubted.append(i)  # still doubted after MAX_RETRIES: kept as measured

    def _probe(
        self, i: int, q0: np.ndarray, r0: np.ndarray
    ) -> Generator[np.ndarray, Measurement, None]:
        """Column ``i`` of ``J0`` from a probe of joint ``i`` at the pose ``(q0, r0)``, and back."""
        step = self.step
        if self.scheme == "forward":
            m1 = yield from self._move(i, step)
            q1, r1 = yield from self._settle(m1)
            dq = q1[i] - q0[i]
            dr = r1 - r0
            yield from self._move(i, -step)
        else:
            m1 = yield from self._move(i, step)
            q1, r1 = yield from self._settle(m1)
            m2 = yield from self._move(i, -2 * step)
            q2, r2 = yield from self._settle(m2)
            dq = q1[i] - q2[i]
            dr = r1 - r2
            yield from self._move(i, step)
        # measured joint displacement; a joint that did not move (locked) gives a zero column
        self.J0[:, i] = dr / dq if abs(dq) > 0.5 * step else 0.0
        if abs(dq) <= 0.5 * step:
            self.still.append(i)


#: Repetitions of one joint's probe after :meth:`Babbling.uncertain` (then it is kept).
MAX_RETRIES = 5
#: Longest hold for a camera frame newer than a probe's end [s] (then the last one is used).
MAX_FRAME_WAIT = 2.0


def motor_babbling(
    plant: Plant,
    start: Measurement,
    dt: float,
    step: float = 1e-3,
    velocity_limit: np.ndarray | None = None,
    scheme: str = "forward",
    samples: int = 1,
) -> tuple[np.ndarray, Measurement]:
    """Estimate ``J0`` by probing each joint of ``plant``, and return the robot to its start.

    A thin driver of :class:`Babbling` (see it for the arguments).

    Returns:
        ``(J0, measurement back at the start pose)``.

    Raises:
        MeasurementError: the plant returned a non-finite measurement.
    """
    b = Babbling(plant.n_joints, plant.task_dim, dt, step, velocity_limit, scheme, samples)
    meas = start
    cmd = b.begin(start)
    while cmd is not None:
        meas = plant.step(cmd, dt)
        if not (np.all(np.isfinite(meas.theta)) and np.all(np.isfinite(meas.position))):
            raise MeasurementError("motor babbling: the plant returned a non-finite measurement")
        cmd = b.send(meas)
    return b.J0, meas
