"""A fault detector on the joint-state observer: thresholds, persistence, hysteresis.

:class:`FaultDetector` turns the observer's ``σ̂`` (:mod:`dmfftc.observer`) into
verdicts with thresholds, persistence times counted over excited samples only, and
hysteresis, and emits :class:`DetectionEvent`\\ s (1-based joints). A joint believed
locked is commanded zero by a closed loop and so no longer excited;
:meth:`FaultDetector.probe_command` returns small symmetric probing velocities for
such joints so that a recovery can be seen, and :meth:`FaultDetector.release` lets a
closed loop give up a lock belief that would leave the task infeasible (the joint is
re-detected within the lock persistence if it is still locked). docs/observer.md
states the rule.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dmfftc.detection_event import EVENT_KINDS, DetectionEvent, EventKind
from dmfftc.detector_zones import DEGRADED, HEALTHY, LOCKED, UNSURE, window_zone, zone
from dmfftc.displacement import DisplacementTest
from dmfftc.errors import ConfigError
from dmfftc.observer import MIN_COMMAND_FLOOR, JointStateObserver
from dmfftc.validation import positive

__all__ = ["EVENT_KINDS", "JOINT_STATES", "SETTINGS", "DetectionEvent", "FaultDetector"]

#: The keyword settings of :class:`FaultDetector` that a scenario's ``[observer]`` table sets
#: (:class:`dmfftc.scenario.parts.ObserverConfig` declares them with the same defaults; a test
#: checks that the two agree). ``effectiveness_tau`` is the detector's own.
SETTINGS: tuple[str, ...] = (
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
    "fast_window",
    "confidence",
    "sigma_std_max",
    "release_conditioning",
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Per-joint beliefs of :class:`FaultDetector`.
JOINT_STATES: tuple[str, ...] = ("healthy", "degraded", "locked")

_HEALTHY, _DEGRADED, _LOCKED = HEALTHY, DEGRADED, LOCKED


class FaultDetector:
    """Decide, per joint, healthy / degraded / locked from the observer's σ̂.

    Decision rule (docs/observer.md), per joint, with σ̂ its estimate:

    * zones: *lock* ``σ̂ < lock_level``; *degrade* ``lock_level ≤ σ̂ < degrade_level``;
      *ok* ``σ̂ ≥ degrade_level``. Hysteresis: a degraded joint goes back to healthy
      only when ``σ̂ ≥ recover_level``; a locked joint leaves the lock only when
      ``σ̂ ≥ lock_release`` (to degraded) or ``σ̂ ≥ recover_level`` (recovered).
    * a belief changes when σ̂ stays in the new zone for the zone's persistence time
      (``lock_persistence``, ``degrade_persistence``, ``recover_persistence``), counted
      over *excited* samples only: while a joint is not driven its σ̂ is frozen and
      proves nothing, so the count pauses.
    * the effectiveness of a degraded joint is an exponential average of σ̂ over
      excited samples (time constant ``effectiveness_tau``).

    Args:
        observer: the joint-state observer to drive (owned: :meth:`update` updates it).
        lock_level, lock_release, degrade_level, recover_level: thresholds on σ̂,
            ``0 < lock_level < lock_release < degrade_level < recover_level``.
        lock_persistence, degrade_persistence, recover_persistence: persistence [s].
        effectiveness_tau: averaging time constant of a degraded joint's σ̂ [s].
        probe_speed: amplitude of the recovery probe [rad/s] (default
            ``max(0.01, 3 · observer.min_command)`` without noise, so that the observer
            sees it, and ``max(0.01, 60 · noise_std / probe_duration)`` with noise, so
            that half a probe moves the joint by 30 σθ for the displacement test).
        probe_period: time between probes of a joint believed locked [s].
        probe_duration: length of one probe, +speed then −speed [s].
        fast_lock: also decide locks by the sliding-window displacement test
            (:mod:`dmfftc.displacement`, :meth:`_lock_test`).
        fast_ratio: a joint that moved less than this fraction of its commanded
            displacement is a lock candidate (< 0.5, so a joint at half speed is not).
        fast_sigmas: and the shortfall must exceed this many standard deviations of
            the measured displacement (the healthy hypothesis rejected at that level).
        fast_samples: consecutive samples the lock test must hold.
        fast_window: longest window of the displacement test [s].
        confidence: under encoder noise, a degraded / recovered verdict from the
            displacement ratio needs ``ratio ± confidence · std`` inside the zone.
        sigma_std_max: under encoder noise, degraded / recovered verdicts come from the
            displacement ratio while its standard deviation is at most this (else the
            belief is held); the observer's σ̂ decides only without noise.
        release_conditioning: under encoder noise, :meth:`settle` gives up old lock
            beliefs that leave the estimated free Jacobian this badly conditioned.
    """

    def __init__(
        self,
        observer: JointStateObserver,
        *,
        lock_level: float = 0.2,
        lock_release: float = 0.35,
        degrade_level: float = 0.8,
        recover_level: float = 0.9,
        lock_persistence: float = 0.002,
        degrade_persistence: float = 0.1,
        recover_persistence: float = 0.02,
        effectiveness_tau: float = 0.02,
        probe_speed: float | None = None,
        probe_period: float = 1.0,
        probe_duration: float = 0.1,
        fast_lock: bool = True,
        fast_ratio: float = 0.2,
        fast_sigmas: float = 6.0,
        fast_samples: int = 1,
        fast_window: float = 0.5,
        confidence: float = 3.0,
        sigma_std_max: float = 0.03,
        release_conditioning: float = 0.05,
    ) -> None:
        if not isinstance(observer, JointStateObserver):
            raise ConfigError(
                f"detector.observer must be a JointStateObserver, got {type(observer).__name__}"
            )
        levels = {}
        for name, value in (
            ("lock_level", lock_level),
            ("lock_release", lock_release),
            ("degrade_level", degrade_level),
            ("recover_level", recover_level),
        ):
            levels[name] = positive(value, f"detector.{name}", "-")
        if not (
            levels["lock_level"]
            < levels["lock_release"]
            < levels["degrade_level"]
            < levels["recover_level"]
        ):
            raise ConfigError(
                "detector levels must satisfy lock_level < lock_release < degrade_level < "
                f"recover_level, got {lock_level}, {lock_release}, {degrade_level}, "
                f"{recover_level}"
            )
        self.observer = observer
        self.lock_level = levels["lock_level"]
        self.lock_release = levels["lock_release"]
        self.degrade_level = levels["degrade_level"]
        self.recover_level = levels["recover_level"]
        self.lock_persistence = positive(lock_persistence, "detector.lock_persistence", "s")
        self.degrade_persistence = positive(
            degrade_persistence, "detector.degrade_persistence", "s"
        )
        self.recover_persistence = positive(
            recover_persistence, "detector.recover_persistence", "s"
        )
        self.effectiveness_tau = positive(effectiveness_tau, "detector.effectiveness_tau", "s")
        self.probe_duration = positive(probe_duration, "detector.probe_duration", "s")
        self.probe_speed = (
            max(0.01, 60.0 * observer.noise_std / self.probe_duration)
            if observer.noise_std > 0 and probe_speed is None
            else max(0.01, 3.0 * observer.min_command)
            if probe_speed is None
            else positive(probe_speed, "detector.probe_speed", "rad/s")
        )
        self.probe_period = positive(probe_period, "detector.probe_period", "s")
        self.fast_lock = bool(fast_lock)
        self.fast_ratio = positive(fast_ratio, "detector.fast_ratio", "-")
        if self.fast_ratio >= 0.5:
            raise ConfigError(f"detector.fast_ratio must be < 0.5, got {fast_ratio}")
        self.fast_sigmas = positive(fast_sigmas, "detector.fast_sigmas", "-")
        if isinstance(fast_samples, bool) or not isinstance(fast_samples, int) or fast_samples < 1:
            raise ConfigError(
                f"detector.fast_samples must be an integer >= 1, got {fast_samples!r}"
            )
        self.fast_samples = fast_samples
        self.confidence = positive(confidence, "detector.confidence", "-")
        self.sigma_std_max = positive(sigma_std_max, "detector.sigma_std_max", "-")
        self.release_conditioning = positive(
            release_conditioning, "detector.release_conditioning", "-"
        )
        self.displacement = DisplacementTest(
            observer.n,
            observer.dt,
            observer.noise_std,
            window=positive(fast_window, "detector.fast_window", "s"),
            sigmas=self.fast_sigmas,
            ratio=self.fast_ratio,
            conf=self.confidence,
            std_target=self.sigma_std_max,
            min_speed=MIN_COMMAND_FLOOR if observer.noise_std > 0 else observer.min_command,
        )
        self._fast_count = np.zeros(observer.n, dtype=np.int64)
        if self.probe_duration > self.probe_period:
            raise ConfigError(
                f"detector.probe_duration ({self.probe_duration:g} s) must be "
                f"<= probe_period ({self.probe_period:g} s)"
            )
        n = observer.n
        self._persist = {
            _HEALTHY: self.recover_persistence,
            _DEGRADED: self.degrade_persistence,
            _LOCKED: self.lock_persistence,
        }
        self._state = np.zeros(n, dtype=np.int64)
        self._candidate = np.full(n, -1, dtype=np.int64)
        self._count = np.zeros(n)
        self._eff = np.ones(n)
        self._locked_at = np.full(n, math.nan)
        self._events: list[DetectionEvent] = []
        self._settled = np.zeros(n, dtype=bool)
        self._t0 = 0.0
        self._t: float | None = None

    def reset(self, theta0: ArrayLike | None = None, t0: float = 0.0) -> None:
        """All joints healthy, no events; resets the observer too.

        Args:
            theta0: the current measured joint angles [rad] (see
                :meth:`JointStateObserver.reset`).
            t0: time of ``theta0`` [s]; the internal clock of :meth:`update` counts from it.
        """
        self.observer.reset(theta0)
        self._state[:] = _HEALTHY
        self._candidate[:] = -1
        self._count[:] = 0.0
        self._eff[:] = 1.0
        self._locked_at[:] = math.nan
        self._events = []
        self._settled[:] = False
        self._t0 = float(t0)
        self._t = None
        self._fast_count[:] = 0
        self._disp_ready = theta0 is not None
        if theta0 is not None:
            self.displacement.reset(np.asarray(theta0, dtype=float))

    @property
    def events(self) -> tuple[DetectionEvent, ...]:
        """All events since the last reset, oldest first."""
        return tuple(self._events)

    def states(self) -> tuple[str, ...]:
        """Belief per joint: ``"healthy"``, ``"degraded"`` or ``"locked"`` (0-based order)."""
        return tuple(JOINT_STATES[s] for s in self._state)

    def locked_mask(self) -> BoolArray:
        """Joints believed locked (bool, (n,)): the rows of A (Eq. (7))."""
        return self._state == _LOCKED

    def speed_scale(self) -> FloatArray:
        """Believed effectiveness per joint: 1 healthy, the estimate degraded, 0 locked."""
        out = np.ones(self.observer.n)
        deg = self._state == _DEGRADED
        out[deg] = np.clip(self._eff[deg], 0.0, 1.0)
        out[self._state == _LOCKED] = 0.0
        return out

    def probe_command(self, t: float) -> FloatArray:
        """Probing velocities [rad/s] to add to the command over ``[t, t + φ)``.

        Zero except for joints believed locked, which are probed every
        ``probe_period`` seconds after the detection with ``+probe_speed`` for half of
        ``probe_duration`` and ``−probe_speed`` for the other half (a joint that has
        recovered comes back to where it was). A probe of a still-locked joint moves
        nothing.
        """
        out = np.zeros(self.observer.n)
        for i in np.flatnonzero(self._state == _LOCKED):
            age = t - self._locked_at[i]
            if age < self.probe_period:
                continue
            phase = age % self.probe_period
            if phase < 0.5 * self.probe_duration:
                out[i] = self.probe_speed
            elif phase < self.probe_duration:
                out[i] = -self.probe_speed
        return out

    def locked_since(self) -> FloatArray:
        """When each joint believed locked was found locked [s] (NaN for the others)."""
        return self._locked_at.copy()

    def settle(
        self, feasible: Callable[[BoolArray], bool], J: ArrayLike | None, t: float
    ) -> BoolArray:
        """The lock beliefs a closed loop can act on at ``t`` [s] (rows of A, Eq. (7)).

        When the believed lock set has changed since the last call and the task is
        infeasible with it (``feasible(mask)`` false), the oldest lock beliefs are given
        up (:meth:`release`) until it is feasible: a locked joint is not driven, so it
        may have recovered unseen. Under encoder noise an estimated Jacobian ``J`` whose
        free columns have ``σ_min/σ_max < release_conditioning`` also counts: noise gives
        a joint the task cannot use (joint 6 of the Jaco2) a spurious column, and the
        rank test alone then keeps a truly infeasible set. Only beliefs at least
        ``probe_period`` old are released for conditioning (a fresh lock is surely still
        one); a joint that is still locked is found again within the lock bound once
        driven.
        """
        lock = self.locked_mask()
        if np.array_equal(lock, self._settled):
            return lock

        def poor(mask: BoolArray) -> bool:
            if J is None or self.observer.noise_std == 0 or not mask.any():
                return False
            s = np.linalg.svd(np.asarray(J)[:, ~mask], compute_uv=False)
            return bool(s[-1] < self.release_conditioning * s[0])

        if not feasible(lock):
            for j in np.argsort(self._locked_at):
                if lock[j]:
                    self.release(int(j) + 1, t)
                    lock = self.locked_mask()
                    if feasible(lock):
                        break
        if poor(lock):
            for j in np.argsort(self._locked_at):
                if lock[j] and self._locked_at[j] <= t - self.probe_period:
                    self.release(int(j) + 1, t)
                    lock = self.locked_mask()
                    if not poor(lock):
                        break
        self._settled = lock.copy()
        return lock

    def release(self, joint: int, t: float) -> DetectionEvent:
        """Give up the belief that ``joint`` (1-based) is locked, at time ``t`` [s].

        For a closed loop whose believed lock set leaves the task infeasible (the
        joint may have recovered unseen, since a locked joint is not driven). The joint
        is healthy again for the controller; if it is still locked, the observer finds
        it again after ``lock_persistence`` of driving.
        """
        i = joint - 1
        if self._state[i] != _LOCKED:
            raise ConfigError(f"detector.release: joint {joint} is not believed locked")
        self._state[i] = _HEALTHY
        self._candidate[i] = -1
        self._count[i] = 0.0
        self._eff[i] = 1.0
        self._locked_at[i] = math.nan
        self.observer.reset_joint(i)
        self.displacement.restart(i)
        event = DetectionEvent(joint, None, float(t), "released", 1.0)
        self._events.append(event)
        return event

    def _lock_test(self, flags: BoolArray, now: float) -> list[DetectionEvent]:
        """Locks from the sliding-window displacement test (not in the paper).

        A joint some window of which says "commanded to move by more than ``fast_sigmas``
        noise standard deviations, and moved less than ``fast_ratio`` of it"
        (:mod:`dmfftc.displacement`) on ``fast_samples`` consecutive samples is declared
        locked, and the observer's σ̂ of that joint is set to 0. Without noise this is the
        one-step test: a lock of a fast joint is found in one sample, where the
        observer's dynamics need ~20 ms.
        """
        out = []
        for i in range(self.observer.n):
            if self._state[i] != _LOCKED and flags[i]:
                self._fast_count[i] += 1
                if self._fast_count[i] >= self.fast_samples:
                    self.observer.set_sigma(i, 0.0)
                    out.append(self._transition(i, _LOCKED, now))
            else:
                self._fast_count[i] = 0
        return out

    def _window_zone(self, state: int, q: float, sd: float) -> int | None:
        """The zone the displacement ratio ``q ± confidence·sd`` is confidently in, or None."""
        z = window_zone(state, q, sd, self.confidence, self.lock_level, self.lock_release,
                        self.degrade_level, self.recover_level)  # fmt: skip
        return None if z == UNSURE else int(z)

    def _zone(self, state: int, s: float) -> int:
        return int(zone(state, s, self.lock_level, self.lock_release, self.degrade_level,
                        self.recover_level))  # fmt: skip

    def update(
        self, theta_measured: ArrayLike, command_previous: ArrayLike, t: float | None = None
    ) -> list[DetectionEvent]:
        """Update the observer and the beliefs; return the events decided at this instant.

        Args:
            theta_measured: joint angles measured now [rad].
            command_previous: the command the joints were given over the gap that just
                ended [rad/s], probes included.
            t: time of the measurement [s] (default: the internal clock, ``t0 + steps·φ``).
        """
        obs = self.observer
        sigma = obs.update(theta_measured, command_previous)
        now = self._t0 + obs.steps * obs.dt if t is None else float(t)
        self._t = now
        a = min(obs.dt / self.effectiveness_tau, 1.0)
        new: list[DetectionEvent] = []
        theta = np.asarray(theta_measured, dtype=float)
        disp = self.displacement
        if not self._disp_ready:
            if np.isfinite(theta).all():
                disp.reset(theta)
                self._disp_ready = True
        else:
            disp.belief[:] = self.speed_scale()
            flags = disp.update(theta, np.asarray(command_previous, dtype=float))
            if self.fast_lock:
                new.extend(self._lock_test(flags, now))
        noisy = obs.noise_std > 0
        # without noise the observer's σ̂ decides (the paper's detector); with noise the
        # displacement ratio does: σ̂'s noise grows with command jitter (camera noise
        # in the feedback), which its predicted std does not see (docs/observer.md)
        trusted = obs.excited if not noisy else np.zeros(obs.n, dtype=bool)
        for i in range(obs.n):
            state = int(self._state[i])
            if trusted[i]:
                s = float(sigma[i])
                zone: int | None = self._zone(state, s)
            elif noisy and self._disp_ready and disp.rho_std[i] <= self.sigma_std_max:
                s = float(disp.rho[i])
                zone = self._window_zone(state, s, float(disp.rho_std[i]))
            else:
                continue
            if zone is None:  # not confidently in any zone: proves nothing, pause
                continue
            self._eff[i] += a * (s - self._eff[i])
            if zone == state:
                self._candidate[i] = -1
                self._count[i] = 0.0
                continue
            if zone != self._candidate[i]:
                self._candidate[i] = zone
                self._count[i] = 0.0
            self._count[i] += obs.dt
            if self._count[i] >= self._persist[zone] - 1e-12:
                new.append(self._transition(int(i), zone, now))
        self._events.extend(new)
        return new

    def _transition(self, i: int, zone: int, now: float) -> DetectionEvent:
        self.displacement.restart(i)
        self._fast_count[i] = 0
        self._state[i] = zone
        self._candidate[i] = -1
        self._count[i] = 0.0
        kind: EventKind
        if zone == _LOCKED:
            kind, eff = "locked", 0.0
            self._locked_at[i] = now
        elif zone == _DEGRADED:
            kind, eff = "degraded", float(np.clip(self._eff[i], 0.0, 1.0))
            self._locked_at[i] = math.nan
        else:
            kind, eff = "recovered", 1.0
            self._locked_at[i] = math.nan
        return DetectionEvent(
            joint=i + 1, onset_s=None, detected_s=now, kind=kind, effectiveness=eff
        )
