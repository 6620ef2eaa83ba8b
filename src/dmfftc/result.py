"""The result of one run: time series, metrics, and ``summary()``, ``save()``, ``plot()``."""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dmfftc.result_format import format_summary, json_safe
from dmfftc.runtime.health import Health

if TYPE_CHECKING:
    from dmfftc.scenario.config import ScenarioConfig

__all__ = ["Result", "controller_name", "median"]


@dataclass
class Result:
    """One run (arrays hold N + 1 samples at ``t_k = k φ``; joints 0-based inside).

    Attributes:
        config: the scenario that was run.
        t: times [s].
        theta: measured joint angles [rad], (N+1, n).
        command: joint-velocity commands [rad/s], (N+1, n); the last row is zero.
        r_d, rd_dot: desired position [m] and velocity [m/s], (N+1, m).
        r_e: measured end-effector position [m], (N+1, m).
        J_est: the controller's Jacobian estimate used for the command of each step.
        J0: the motor-babbling estimate.
        residual: ‖e(y)‖ of Eq. (26) left by the solver at each step.
        locked: joints locked at each sample (mask).
        speed_limit: per-joint speed limit in force [rad/s] (inf: none).
        loop_seconds: wall time of the control loop [s] (numba's compilation excluded).
        compile_seconds: wall time [s] spent before the loop compiling numba's kernels or
            loading them from its cache (seconds on a cold cache, milliseconds warm; it
            includes the few plant steps of the motor babbling); 0 if not measured.
        rejected_measurements: non-finite measurements the controller refused.
        estimator_failures: steps where the estimate became non-finite and was reset to
            the last finite one.
        theta_measured, r_measured: what the sensors delivered to the controller (the
            same arrays as ``theta``/``r_e``, the truth, when the sensors are ideal).
        sigma_hat, y_tilde, lambda_tilde: for ``detect`` runs, the observer's estimated
            joint conditions σ̂, distance variables ỹ_r and diag(Λ̃) at each sample.
        believed_locked: for ``detect`` runs, the joints the detector believed locked.
        detections: for ``detect`` runs, the detector's
            :class:`~dmfftc.detector.DetectionEvent` list (onsets from the schedule).
        outlier_measurements, stale_measurements: samples the runtime's gate rejected.
        runtime_health: what the runtime reported in the loop (warnings, an abort);
            :attr:`health` adds what the logged series show (the same rule for both engines).
    """

    config: ScenarioConfig
    t: np.ndarray
    theta: np.ndarray
    command: np.ndarray
    r_d: np.ndarray
    rd_dot: np.ndarray
    r_e: np.ndarray
    J_est: np.ndarray
    J0: np.ndarray
    residual: np.ndarray
    locked: np.ndarray
    speed_limit: np.ndarray
    loop_seconds: float
    rejected_measurements: int = 0
    estimator_failures: int = 0
    theta_measured: np.ndarray | None = None
    r_measured: np.ndarray | None = None
    sigma_hat: np.ndarray | None = None
    y_tilde: np.ndarray | None = None
    lambda_tilde: np.ndarray | None = None
    believed_locked: np.ndarray | None = None
    detections: list[Any] = field(default_factory=list)
    compile_seconds: float = 0.0
    outlier_measurements: int = 0
    stale_measurements: int = 0
    runtime_health: Health | None = None
    _J_true: np.ndarray | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        """Scenario name."""
        return self.config.name

    @property
    def controller_name(self) -> str:
        """The controller that ran: ``model-free``, ``model-based``, ``pseudoinverse``, or a
        model-based kind with ``-open`` when it used the model's position (feedback =
        ``model``) instead of the measured one (the names of ``dmfftc compare``)."""
        return controller_name(self.config)

    @property
    def jacobian_source(self) -> str:
        """Where the controller's Jacobian came from: the estimator's name for the
        model-free controller, ``model`` for the baselines (a DH model's Jacobian)."""
        from dmfftc.estimator import resolve_estimator

        if self.config.controller.kind == "model-free":  # "auto" resolved against the sensors
            return resolve_estimator(self.config.estimator.kind, self.config.sensors)
        return "model"

    @property
    def steps(self) -> int:
        """Number of control steps."""
        return len(self.t) - 1

    @functools.cached_property
    def error_mm(self) -> np.ndarray:
        """Position tracking error ‖p_d − p_e‖ [mm] at each sample."""
        return 1e3 * np.linalg.norm(self.r_d[:, :3] - self.r_e[:, :3], axis=1)

    @property
    def orientation_error_deg(self) -> np.ndarray | None:
        """For the pose task: the angle of ``R_d R_eᵀ`` [deg] at each sample."""
        if self.r_d.shape[1] != 6:
            return None
        from scipy.spatial.transform import Rotation

        relative = (
            Rotation.from_rotvec(self.r_d[:, 3:]) * Rotation.from_rotvec(self.r_e[:, 3:]).inv()
        )
        return np.degrees(relative.magnitude())

    @property
    def rmse_mm(self) -> float:
        """Root mean square of the tracking error norm over all samples [mm]."""
        return float(np.sqrt(np.mean(self.error_mm**2)))

    @property
    def max_error_mm(self) -> float:
        """Largest tracking error [mm]."""
        return float(self.error_mm.max())

    @functools.cached_property
    def health(self) -> Health:
        """The run's :class:`~dmfftc.runtime.health.Health` (docs/runtime.md, "Health").

        From the logged series, so the readable loop and the fast engine agree: the
        measured error ``‖r_d − r_measured‖`` against the loss threshold of the scenario's
        :class:`~dmfftc.runtime.config.HealthConfig` (following the declared camera
        noise), the Jacobian estimates against ``J0`` (blow-up), the rejection counters,
        plus the runtime's own warnings and abort.
        """
        from dmfftc.runtime.core import config_warnings
        from dmfftc.runtime.health import count_warnings, first_loss

        cfg = self.config
        hc = cfg.health
        rt = self.runtime_health
        warnings: list[str] = list(rt.warnings) if rt is not None else []
        for w in config_warnings(cfg.estimator, cfg.dt, cfg.sensors):
            if w not in warnings:
                warnings.insert(0, w)
        if rt is None:  # the fast engine: the counters the runtime would have turned into lines
            warnings += count_warnings(
                {
                    "nonfinite": self.rejected_measurements,
                    "outlier": self.outlier_measurements,
                    "stale": self.stale_measurements,
                    "estimator_failures": self.estimator_failures,
                }
            )
        with np.errstate(over="ignore", invalid="ignore"):  # a blown-up estimate: inf, reported
            norms = np.sqrt(np.sum(self.J_est**2, axis=(1, 2)))
        j0 = max(float(np.linalg.norm(self.J0)), 1e-12)
        blown = np.flatnonzero(~(norms <= hc.blowup_ratio * j0))
        blow_note = ""
        if blown.size:
            k = int(blown[0])
            blow_note = (
                f"the Jacobian estimate blew up (‖Ĵ‖_F > {hc.blowup_ratio:g}·‖J0‖_F from "
                f"t = {self.t[min(k, self.steps)]:.4g} s)"
            )
            warnings.append(blow_note)
        if rt is not None and rt.status == "aborted":
            return Health("aborted", rt.first_loss_s, rt.reason, tuple(warnings))
        r_meas = self.r_measured if self.r_measured is not None else self.r_e
        err = 1e3 * np.linalg.norm(self.r_d[:, :3] - r_meas[:, :3], axis=1)
        thr = hc.threshold_mm(cfg.sensors.position_noise)
        t0 = first_loss(self.t, err, thr, hc.loss_persistence, cfg.dt)
        if t0 is None:
            if rt is not None and rt.status == "tracking_lost":  # e.g. the motion check
                return Health("tracking_lost", rt.first_loss_s, rt.reason, tuple(warnings))
            return Health("ok", None, "", tuple(warnings))
        reason = (
            f"measured tracking error above {thr:.3g} mm for {hc.loss_persistence:g} s "
            f"from t = {t0:.4g} s (max {float(np.max(err)):.3g} mm)"
        )
        if blow_note:
            reason += "; " + blow_note
        elif self.estimator_failures:
            reason += "; the Jacobian estimate became non-finite during the run"
        return Health("tracking_lost", t0, reason, tuple(warnings))

    @property
    def status(self) -> str:
        """``ok``, ``tracking_lost`` or ``aborted`` (see :attr:`health`)."""
        return self.health.status

    @property
    def first_loss_s(self) -> float | None:
        """Time of the first loss [s], or ``None``."""
        return self.health.first_loss_s

    @property
    def reason(self) -> str:
        """Why the status is not ``ok`` (``""`` when it is)."""
        return self.health.reason

    @property
    def warnings(self) -> tuple[str, ...]:
        """Warnings of the run, one line each."""
        return self.health.warnings

    def true_jacobian(self) -> np.ndarray:
        """The plant robot's position Jacobian along the run (evaluation only), (N+1, 3, n)."""
        if self._J_true is None:
            robot = self.config.robot
            self._J_true = np.stack([robot.jacobian(q) for q in self.theta])
        return self._J_true

    def locked_motion(self) -> list[dict[str, Any]]:
        """For each lock window of each joint: the largest motion while locked [rad].

        Motion is ``max |θ_j(t) − θ_j(t_start)|`` over the samples from the onset to
        one sample after the window's last locked gap.
        """
        out = []
        N = self.steps
        for j in range(self.locked.shape[1]):
            # lock windows [k0, k) of the samples 0..N-1, found at once (not sample by sample)
            edges = np.diff(np.concatenate(([0], self.locked[:N, j].astype(np.int8), [0])))
            for k0, k in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
                seg = self.theta[k0 : k + 1, j]
                out.append(
                    {
                        "joint": j + 1,
                        "start_s": float(self.t[k0]),
                        "end_s": float(self.t[k]),
                        "max_motion_rad": float(np.max(np.abs(seg - seg[0]))),
                    }
                )
        return out

    def speed_limit_report(self) -> list[dict[str, Any]]:
        """Per speed-limited joint: the limit and the largest commanded and measured speeds."""
        out = []
        N = self.steps
        measured = np.abs(np.diff(self.theta, axis=0)) / np.diff(self.t)[:, None]
        for j in range(self.speed_limit.shape[1]):
            lim = self.speed_limit[:N, j]
            on = np.isfinite(lim)
            if not on.any():
                continue
            over_cmd = np.abs(self.command[:N, j])[on] - lim[on]
            over_meas = measured[on, j] - lim[on]
            out.append(
                {
                    "joint": j + 1,
                    "limit_rad_s": float(lim[on].min()),
                    "max_command_over_limit": float(max(over_cmd.max(), 0.0)),
                    "max_speed_over_limit": float(max(over_meas.max(), 0.0)),
                }
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON summary (see the README for the fields)."""
        cfg = self.config
        res = self.residual[:-1] if self.steps else self.residual
        h = self.health
        return {
            "scenario": cfg.name,
            "status": h.status,
            "first_loss_s": h.first_loss_s,
            "reason": h.reason,
            "warnings": list(h.warnings),
            "robot": cfg.robot.name,
            "solver": cfg.controller.solver,
            "iterations": cfg.controller.iterations if cfg.controller.solver == "lvi" else None,
            "controller": self.controller_name,
            "estimator": self.jacobian_source,
            "dt": cfg.dt,
            "duration": cfg.duration,
            "steps": self.steps,
            "rmse_mm": self.rmse_mm,
            "max_error_mm": self.max_error_mm,
            "paper_rmse_mm": cfg.paper_rmse_mm,
            "loop_seconds": self.loop_seconds,
            "compile_seconds": self.compile_seconds,
            "residual_median": median(res),
            "residual_max": float(np.max(res)),
            "locked_joints": self.locked_motion(),
            "speed_limits": self.speed_limit_report(),
            "faults": [f.describe() for f in cfg.faults],
            "rejected_measurements": self.rejected_measurements,
            "estimator_failures": self.estimator_failures,
            "outlier_measurements": self.outlier_measurements,
            "stale_measurements": self.stale_measurements,
            "detect": cfg.detect,
            "task": cfg.task,
            "orientation_rmse_deg": None
            if (o := self.orientation_error_deg) is None
            else float(np.sqrt(np.mean(o**2))),
            "orientation_max_deg": None if o is None else float(o.max()),
            "detections": [
                {
                    "joint": e.joint,
                    "onset_s": e.onset_s,
                    "detected_s": e.detected_s,
                    "kind": e.kind,
                    "effectiveness": e.effectiveness,
                    "latency_s": e.latency_s,
                }
                for e in self.detections
            ],
        }

    def summary(self) -> str:
        """A few human-readable lines (:func:`dmfftc.result_format.format_summary`)."""
        return format_summary(self)

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write ``timeseries.npz`` and ``summary.json`` into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        npz = directory / "timeseries.npz"
        np.savez_compressed(
            npz,
            t=self.t,
            theta=self.theta,
            command=self.command,
            r_d=self.r_d,
            rd_dot=self.rd_dot,
            r_e=self.r_e,
            J_est=self.J_est,
            J_true=self.true_jacobian(),
            residual=self.residual,
            locked=self.locked,
            speed_limit=self.speed_limit,
        )
        js = directory / "summary.json"
        js.write_text(json.dumps(json_safe(self.to_dict()), indent=2) + "\n")
        return {"timeseries": npz, "summary": js}

    def plot(self, directory: str | Path, jacobian_joint: int | None = None) -> dict[str, Path]:
        """Write the PNG figures of ``dmfftc run --out`` into ``directory``.

        The figures of :func:`dmfftc.plotting.save_figures` (path, error, joint angles and
        velocities, a Jacobian column, and the observer for a ``detect`` run) and
        ``stroboscopic.png`` (:func:`dmfftc.animation.plot_stroboscopic`, the arm every 1 s).

        Returns:
            Figure name → file written.
        """
        from dmfftc.animation import plot_stroboscopic
        from dmfftc.plotting import save_figures

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        out = save_figures(self, directory, jacobian_joint=jacobian_joint)
        out["stroboscopic"] = directory / "stroboscopic.png"
        plot_stroboscopic(self).savefig(out["stroboscopic"], dpi=110)
        return out


def median(values: np.ndarray) -> float:
    """``np.median`` of the values, the same float, without ``np.median``'s import of ``numpy.ma``.

    ``np.median`` tests its result for ``numpy.ma``'s masked arrays, which imports that module:
    0.01 s of a warm ``dmfftc run`` that needs nothing else from it. NaN anywhere gives NaN,
    as there; an empty input gives NaN (``np.median`` warns).
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size == 0 or bool(np.isnan(a).any()):
        return math.nan
    half = a.size // 2
    if a.size % 2:
        return float(np.partition(a, half)[half])
    part = np.partition(a, (half - 1, half))
    return float((part[half - 1] + part[half]) / 2.0)  # np.median's mean of the two


def controller_name(config: ScenarioConfig) -> str:
    """The controller of ``config`` by its ``dmfftc compare`` name: the kind, with
    ``-open`` for a baseline that uses its model's position (``feedback = "model"``)."""
    ctrl = config.controller
    open_loop = ctrl.kind != "model-free" and ctrl.feedback == "model"
    return f"{ctrl.kind}-open" if open_loop else ctrl.kind
