"""The streaming runtime: :class:`Controller`, one control path for simulation and hardware.

A state machine (docs/runtime.md):

- ``babbling``: after :meth:`Controller.start` without ``J0``, :meth:`Controller.step` emits
  the probe commands of motor babbling (Sec. IV-B, :class:`~dmfftc.estimator.babbling.Babbling`)
  and learns ``J0`` from the answers; then it tracks.
- ``tracking``: each :meth:`Controller.step` gates the measurement
  (:class:`~dmfftc.runtime.guard.MeasurementGate`), updates the detector (Sec. V, when an
  observer is configured), solves QP2 (Eqs. (12)–(20)) on the learned Jacobian, passes the
  command through the safety clamp (:mod:`dmfftc.runtime.safety`) and the health monitor
  (:mod:`dmfftc.runtime.health`).
- ``holding``: the command is zero (after the ``stop`` policy, an abort, or :meth:`hold`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError, EstimatorDivergedError, InfeasibleError, MeasurementError
from dmfftc.estimator.babbling import Babbling, babble_samples
from dmfftc.plant.base import Measurement
from dmfftc.runtime.config import HealthConfig, JointLimits, SafetyConfig
from dmfftc.runtime.core import build_core, config_warnings
from dmfftc.runtime.faults import known_faults
from dmfftc.runtime.guard import ACCEPTED, NONFINITE, OUTLIER, STALE, MeasurementGate, as_vector
from dmfftc.runtime.health import Health, HealthMonitor, MotionCheck, count_warnings
from dmfftc.runtime.safety import clamp_command
from dmfftc.runtime.target import Target
from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig, ObserverConfig
from dmfftc.sensors import SensorConfig
from dmfftc.validation import positive

__all__ = ["STATES", "Controller"]


@njit(cache=True)
def _distance3(a, b):  # type: ignore[no-untyped-def]
    """‖a[:3] − b[:3]‖ (one compiled call: it runs every control step)."""
    s = 0.0
    for i in range(3):
        d = a[i] - b[i]
        s += d * d
    return math.sqrt(s)


#: States of the runtime (plus ``idle`` before :meth:`Controller.start`).
STATES = ("babbling", "tracking", "holding")


class Controller:
    """The DMFFTC controller as a streaming runtime for one's own loop.

    Args:
        limits: the robot's joints and datasheet limits.
        dt: sampling gap φ [s].
        task_dim: m (3: position; 6: pose).
        controller, estimator: QP/solver and Jacobian-estimator settings.
        observer: joint-state observer settings: faults are then found online (Sec. V);
            ``None``: the caller tells the known faults (:meth:`set_known_faults`).
        safety: measurement gate settings.
        health: loss threshold and the policy on loss (``continue``/``stop``).
        joint_noise, position_noise: declared sensor noise σ_θ [rad], σ_r [m] (0: ideal);
            a shortcut for ``sensors``.
        sensors: the declared sensors (noise, camera rate and latency); they choose the
            estimator of ``estimator.kind = "auto"`` and tune the ``fused`` one.
        model: for the model-based baselines only: the kinematic model (a ``DHRobot``).
    """

    def __init__(
        self,
        limits: JointLimits,
        dt: float = 1e-3,
        task_dim: int = 3,
        controller: ControllerConfig | None = None,
        estimator: EstimatorConfig | None = None,
        observer: ObserverConfig | None = None,
        safety: SafetyConfig | None = None,
        health: HealthConfig | None = None,
        *,
        joint_noise: float = 0.0,
        position_noise: float = 0.0,
        model: Any = None,
        sensors: SensorConfig | None = None,
    ) -> None:
        if not isinstance(limits, JointLimits):
            raise ConfigError("limits must be a dmfftc.JointLimits(names, lower, upper, velocity)")
        dt = positive(dt, "dt", "s")
        if task_dim not in (3, 6):
            raise ConfigError(f"task_dim must be 3 (position) or 6 (pose), got {task_dim!r}")
        if sensors is not None:
            if joint_noise or position_noise:
                raise ConfigError(
                    "give the sensor noise in sensors= or as joint_noise=/position_noise=, not both"
                )
            joint_noise, position_noise = sensors.joint_noise, sensors.position_noise
        else:
            sensors = SensorConfig(joint_noise=joint_noise, position_noise=position_noise)
        self.limits = limits
        self.n, self.m, self.dt = limits.n, int(task_dim), dt
        self.controller_config = controller or ControllerConfig()
        self.estimator_config = estimator or EstimatorConfig()
        self.safety = safety or SafetyConfig()
        self.health_config = health or HealthConfig()
        self.joint_noise, self.position_noise = float(joint_noise), float(position_noise)
        self.sensors = sensors
        self.core = build_core(
            limits, dt, self.m, self.controller_config, self.estimator_config, model, sensors
        )
        self.detector = None if observer is None else observer.build(self.n, dt, self.joint_noise)
        est = self.estimator_config
        self._babbling = Babbling(
            self.n,
            self.m,
            dt,
            est.babble_step,
            limits.velocity,
            est.babble_scheme,
            babble_samples(est.babble_samples, self.joint_noise, self.position_noise),
        )
        self.state = "idle"
        self._zero = np.zeros(self.n)
        self._known_locked = np.zeros(self.n, dtype=bool)
        self._known_limit = np.full(self.n, np.inf)
        self._reset_loop()
        self._config_warnings = config_warnings(est, dt, sensors)

    def _reset_loop(self) -> None:
        self.gate = MeasurementGate(
            self.dt, self.limits.velocity, self.joint_noise, self.position_noise, self.safety
        )
        self.monitor = HealthMonitor(
            self.health_config.threshold_mm(self.position_noise),
            self.health_config.loss_persistence,
            self.dt,
        )
        self.motion_check = MotionCheck(self.dt, self.position_noise, self.joint_noise)
        self._k = 0
        self._last = self._zero.copy()
        self._theta_ref: np.ndarray | None = None
        self._believed = np.zeros(self.n, dtype=bool)
        self._babble_begun = False
        self._babble_nonfinite = 0
        self._late = 0
        self._missed = 0
        self._missed_run = 0
        self._uncertain = False  # see command_uncertain()
        self._theta_judged: np.ndarray | None = None
        st = self.safety.stale_after
        self._stale_after = st if st > 0 else 10 * self.dt

    # ---- public state -------------------------------------------------------------
    @property
    def J(self) -> np.ndarray:
        """The current Jacobian estimate Ĵ (m×n)."""
        return self.core.J

    @property
    def residual(self) -> float:
        """The solver's residual ‖e(y)‖ (Eq. (26)) at the last step."""
        return self.core.residual

    @property
    def t(self) -> float:
        """The runtime's clock [s]: k·dt after k tracking steps."""
        return self._k * self.dt

    @property
    def health(self) -> Health:
        """Status, first loss, reason and warnings so far."""
        h = self.monitor.health()
        warnings = self._config_warnings + list(h.warnings) + count_warnings(self.counts)
        return Health(h.status, h.first_loss_s, h.reason, tuple(warnings))

    @property
    def events(self) -> tuple[Any, ...]:
        """The detector's :class:`~dmfftc.detector.DetectionEvent` list (1-based joints)."""
        return () if self.detector is None else tuple(self.detector.events)

    @property
    def believed_locked(self) -> np.ndarray:
        """Joints the detector believes locked at the last step (mask)."""
        return self._believed.copy()

    @property
    def counts(self) -> dict[str, int]:
        """Rejected samples by cause, estimator resets and non-finite solver outputs."""
        return {
            "nonfinite": self.core.rejected_measurements + self._babble_nonfinite,
            "outlier": self.gate.counts[OUTLIER],
            "stale": self.gate.counts[STALE],
            "reacquired": self.gate.reacquired,
            "late": self._late,
            "missed": self._missed,
            "estimator_failures": self.core.estimator_failures,
            "solver_failures": self.core.solver_failures,
        }

    # ---- control --------------------------------------------------------------------
    def start(self, measurement: Measurement, J0: np.ndarray | None = None) -> None:
        """Start at ``measurement``: with ``J0`` [m×n] track at once, else babble first."""
        theta, r = self._checked(measurement)
        if not (np.isfinite(theta).all() and np.isfinite(r).all()):
            raise MeasurementError("start: the first measurement must be finite")
        self._reset_loop()
        if self.detector is not None:
            self.detector.reset(theta, t0=0.0)
        if J0 is None:
            self.state = "babbling"
            self._babble_begun = False
            # a known speed limit bounds the probes too (else the clamp would shorten them)
            self._babbling.vmax = np.minimum(self.limits.velocity, self._known_limit)
            self.gate.reset(theta, r, None)  # the gate also screens the probe answers
            return
        J0 = np.asarray(J0, dtype=float)
        if J0.shape != (self.m, self.n) or not np.isfinite(J0).all():
            raise MeasurementError(
                f"J0 must be a finite {self.m}×{self.n} matrix, got shape {J0.shape}"
            )
        self._begin_tracking(Measurement(theta, r, measurement.t, measurement.position_t), J0)

    def _begin_tracking(self, meas: Measurement, J0: np.ndarray) -> None:
        self.core.reset(meas, J0)
        self.core.blowup_ratio = self.health_config.blowup_ratio
        # no stamp yet: the first step may (and in simulate does) see this very sample again
        self.gate.reset(meas.theta, meas.position, None)
        self._theta_ref = meas.theta.copy()
        self.state = "tracking"
        self.J0 = J0.copy()

    def set_known_faults(
        self,
        locked: Sequence[int] | np.ndarray | None = None,
        speed_limit: Mapping[int, float] | Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Tell the controller the faults the caller knows, from the next step on.

        Args:
            locked: a mask (n,) of bools, or the 1-based numbers of the locked joints.
            speed_limit: (n,) degraded speed limits [rad/s] (inf: none), or a mapping
                ``{joint (1-based): limit}``. ``None``: no change.
        """
        self._known_locked, self._known_limit = known_faults(
            self.n, locked, speed_limit, self._known_locked, self._known_limit
        )

    def missed(self) -> np.ndarray:
        """No measurement arrived for this control instant: a zero command (n,) [rad/s].

        The gap is counted (``counts['missed']``) and, once it lasts longer than
        ``safety.stale_after``, reported as a warning; the estimator restarts its
        differences at the next sample. For a loop that runs on its own clock (a bridge).
        """
        if self.state == "tracking":
            self.core.reject()
            self._missed += 1
            self._missed_run += 1
            if self._missed_run * self.dt > self._stale_after:
                self.monitor.warn(
                    f"no measurement for more than safety.stale_after = {self._stale_after:.3g} s: "
                    f"commanding zero"
                )
            return self._send(self._zero.copy())
        return self._zero.copy()

    def command_uncertain(self) -> None:
        """The command of the gap now running may not be applied as sent (a bridge's call).

        E.g. it reached the robot after the robot's deadline (the robot then keeps its
        previous command for this gap), or the robot steps several gaps before the next
        sample. The observer then judges the next sample's motion against the measured
        motion itself, ``(θ_{k+1} − θ_k)/φ``, instead of the sent command: that gap gives
        no evidence of a fault (it cannot raise a false lock alarm, nor find a lock).
        While babbling, the probe under way is measured again from a fresh start pose
        (:meth:`~dmfftc.estimator.babbling.Babbling.uncertain`).
        The estimator and the safety clamp are unaffected.
        """
        self._uncertain = True

    def hold(self, reason: str = "hold requested") -> None:
        """Go to ``holding``: every command is zero from now on."""
        self.state = "holding"
        self.monitor.warn(f"holding: {reason}")

    def _checked(self, measurement: Measurement) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(measurement, Measurement):
            raise MeasurementError(
                "measurement must be a dmfftc.Measurement(theta, position, t=None, position_t=None)"
            )
        return (
            as_vector(measurement.theta, self.n, "measurement.theta"),
            as_vector(measurement.position, self.m, "measurement.position"),
        )

    def step(self, measurement: Measurement, target: Target | None = None) -> np.ndarray:
        """One control instant: the joint-velocity command (n,) [rad/s] for the coming gap.

        ``target`` may be ``None`` while babbling (and gives a zero command otherwise).

        Raises:
            MeasurementError: a measurement of the wrong shape or dtype.
            InfeasibleError: the known locked joints leave a task the free joints cannot
                serve (the runtime is then holding).
        """
        if self.state == "idle":
            raise MeasurementError("Controller.step before Controller.start(measurement)")
        theta, r = self._checked(measurement)
        if theta is not measurement.theta or r is not measurement.position:
            measurement = Measurement(theta, r, measurement.t, measurement.position_t)
        self._missed_run = 0
        if self.state == "babbling":
            return self._babble(measurement, target)
        pd = vd = None
        if target is not None:
            pd = as_vector(target.position, self.m, "target.position")
            vd = (
                np.zeros(self.m)
                if target.velocity is None
                else as_vector(target.velocity, self.m, "target.velocity")
            )
        if self.state == "holding":
            return self._send(self._zero.copy())
        verdict = self.gate.check(theta, r, measurement.t)
        if verdict in (OUTLIER, STALE) or pd is None:  # no target: hold still
            self.core.reject()
            if verdict == ACCEPTED:
                self._theta_ref = theta
            return self._send(self._zero.copy())
        if verdict == ACCEPTED:
            self._theta_ref = theta
            if self.gate.last_gap > self._stale_after:
                self._late += 1
                self.monitor.warn(
                    f"measurements arrived late: a gap of {self.gate.last_gap:.3g} s > "
                    f"safety.stale_after = {self._stale_after:.3g} s (see counts['late'])"
                )
        assert pd is not None and vd is not None
        t = self._k * self.dt
        try:
            cmd = self._track(measurement, pd, vd, t, verdict == NONFINITE)
        except EstimatorDivergedError as e:
            self.monitor.abort(t, str(e))
            self.state = "holding"
            return self._send(self._zero.copy())
        except InfeasibleError as e:
            self.monitor.abort(t, str(e))
            self.state = "holding"
            raise
        if verdict == ACCEPTED:
            err = 1e3 * _distance3(pd, r)
            lost = self.monitor.update(t, err)
            mc = self.motion_check
            tm = t if measurement.t is None else float(measurement.t)  # the stamps' clock
            if mc.update(tm, theta, r, measurement.position_t, self.core.estimator.J):
                self.monitor.implausible(t, mc.z, mc.limit)
                lost = True
            if lost and self.health_config.on_loss == "stop":
                self.state = "holding"
                cmd = self._zero.copy()
        return self._send(cmd)

    def _track(
        self, meas: Measurement, pd: np.ndarray, vd: np.ndarray, t: float, nonfinite: bool
    ) -> np.ndarray:
        det = self.detector
        if det is None or nonfinite:
            return self.core.step_checked(meas, pd, vd, self._known_locked, self._known_limit)
        if self._k > 0:  # θ_k against what the joints were sent over [t_{k-1}, t_k)
            applied = self._last
            if self._uncertain and self._theta_judged is not None:  # command_uncertain()
                applied = (meas.theta - self._theta_judged) / self.dt
            det.update(meas.theta, applied, t=t)
        self._uncertain = False
        self._theta_judged = meas.theta
        # a joint may have recovered unseen: the oldest lock beliefs are given up while
        # the task is infeasible (under noise: ill-conditioned) with them
        lock = det.settle(self.core.feasible, self.core.J, t)
        self._believed = lock
        scale = det.speed_scale()
        degraded = (scale < 1.0) & ~lock
        bound = np.where(degraded, scale * self.limits.velocity, np.inf)
        cmd = self.core.step_checked(meas, pd, vd, lock | self._known_locked, bound)
        if degraded.any():
            cmd[degraded] /= scale[degraded]
        return cmd + det.probe_command(t)

    def _clamp(self, cmd: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return clamp_command(
            cmd,
            theta,
            self.limits.lower,
            self.limits.upper,
            self.limits.velocity,
            self._known_limit,
            self._known_locked,
        )

    def _send(self, cmd: np.ndarray) -> np.ndarray:
        cmd = self._zero.copy() if self._theta_ref is None else self._clamp(cmd, self._theta_ref)
        self.gate.sent(cmd, self.dt)
        self.core.estimator.commanded(cmd, self.dt)
        self._last = cmd
        self._k += 1
        return cmd

    def _babble(self, meas: Measurement, target: Target | None) -> np.ndarray:
        verdict = self.gate.check(meas.theta, meas.position, meas.t)
        if verdict != ACCEPTED:
            # hold still; the probe answer is the next good sample (the pose did not change)
            self._babble_nonfinite += verdict == NONFINITE
            self.gate.sent(self._zero, self.dt)
            return self._zero.copy()
        if self._uncertain:  # command_uncertain(): the probe under way is measured again
            self._babbling.uncertain()
            self._uncertain = False
        if not self._babble_begun:  # this sample is the start pose
            self._babble_begun = True
            nxt = self._babbling.begin(meas)
        else:
            nxt = self._babbling.send(meas)
        if nxt is not None:
            cmd = self._clamp(nxt, meas.theta)
            self.gate.sent(cmd, self.dt)
            return cmd
        b = self._babbling
        if b.retries:
            self.monitor.warn(f"babbling: {b.retries} probe(s) measured again after late commands")
        if b.doubted:
            joints = ", ".join(str(i + 1) for i in b.doubted)
            self.monitor.warn(f"babbling: the probes of joint(s) {joints} stayed late; kept")
        unknown = [i for i in b.still if not self._known_locked[i]]
        if unknown:
            joints = ", ".join(str(i + 1) for i in unknown)
            self.monitor.warn(
                f"babbling: joint(s) {joints} did not move when probed (locked, or at an angle "
                "limit): their columns of J0 are zero"
            )
        self._begin_tracking(meas, self._babbling.J0.copy())
        if target is None:
            return self._send(self._zero.copy())
        return self.step(meas, target)
