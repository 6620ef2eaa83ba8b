"""One episode of the fast engine: prepared in Python, then run in the compiled kernel.

:func:`prepare` does what :func:`~dmfftc.engine.simulate_fast` does before its loop (the
motor babbling, the path samples, the controller and every argument of
:func:`~dmfftc.engine_kernel._episode_kernel`); :meth:`PreparedEpisode.load_kernel` compiles
the kernel or loads it from numba's cache; :meth:`PreparedEpisode.run` runs every step,
pausing where Python must act (the controller's rank check when the locked set changes, the
errors the readable loop raises) and, under ``health.on_loss = "stop"``, running the episode
again holding from its loss step; :meth:`PreparedEpisode.result` builds the
:class:`~dmfftc.result.Result`. :func:`~dmfftc.engine.simulate_fast`,
:mod:`dmfftc.batch_pool` and the benchmarks use these pieces.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
from typing import Any

import numpy as np

from dmfftc.controller import DMFFTCController
from dmfftc.engine_coverage import unsupported_reason
from dmfftc.engine_detect import D_OVERFLOW, T_DI, T_WANT, detect_arguments, detection_fields
from dmfftc.engine_estimator import estimator_arguments, mirrored
from dmfftc.engine_fused import fused_arguments
from dmfftc.engine_glue import (
    BAD_PROBLEM,
    CHART,
    DIVERGED,
    DONE,
    EST_FAILURES,
    HOLD,
    REJECTED,
    SOLVER_EXACT,
    SOLVER_LVI,
    SOLVER_PINV,
    plant_step,
)
from dmfftc.engine_health import loss_step, runtime_health
from dmfftc.engine_inputs import (
    RecordingPlant,
    fault_timeline,
    objective_arguments,
    path_samples,
)
from dmfftc.engine_kernel import _episode_kernel
from dmfftc.engine_modules import KERNEL_MODULES
from dmfftc.engine_plain import plain_steps
from dmfftc.engine_prepare import sense_arguments
from dmfftc.engine_sensors import S_OUTLIERS, S_STALE
from dmfftc.errors import ConfigError, EstimatorDivergedError, InfeasibleError
from dmfftc.estimator import motor_babbling
from dmfftc.estimator.babbling import babble_samples
from dmfftc.kernel_cache import refresh_kernel_cache
from dmfftc.plant.base import Plant
from dmfftc.pseudoinverse import PseudoinverseController
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.sensors import SensedPlant
from dmfftc.simulation import build_controller
from dmfftc.solver.base import raise_for_problem_code
from dmfftc.solver.exact import ExactSolver
from dmfftc.solver.lvi import LVISolver
from dmfftc.task import CHART_SINGULAR

__all__ = ["PreparedEpisode", "load_kernel", "prepare"]


def _refresh_cache() -> None:
    """Flush numba's cache of the fused kernels if a module compiled into them has changed."""
    kernels = (("plant_step", plant_step), ("plain_steps", plain_steps))
    refresh_kernel_cache((*kernels, ("_episode_kernel", _episode_kernel)), KERNEL_MODULES)


def _solver_settings(controller: DMFFTCController) -> tuple[int, int, float]:
    """``(kind, iterations, tol)`` of the controller's solver, or ConfigError if not mirrored."""
    solver = controller.solver
    # the model-based baseline's open loop (feedback = "model") is its model's position
    fb = controller.position_model
    if type(controller) not in (DMFFTCController, PseudoinverseController) or (
        fb is not None and getattr(fb, "__self__", None) is not controller.estimator
    ):
        raise ConfigError(
            "the fast engine mirrors DMFFTCController and PseudoinverseController only; use "
            "dmfftc.simulate"
        )
    mirrored(controller.estimator)  # or ConfigError
    if type(controller) is PseudoinverseController:
        return SOLVER_PINV, 0, 0.0
    if type(solver) is LVISolver and solver.warm_start:
        return SOLVER_LVI, solver.iterations_per_call, solver.tol
    if type(solver) is ExactSolver and not solver.strict:
        return SOLVER_EXACT, solver.max_iterations, solver.tol
    raise ConfigError("the fast engine mirrors the warm-started LVISolver and the non-strict "
                      "ExactSolver only; use dmfftc.simulate")  # fmt: skip


def load_kernel(prep: PreparedEpisode) -> None:
    """Compile ``prep``'s kernel, or load it from numba's cache, before its loop is timed.

    A no-op call: step N only records the current measurement (rewritten at the end), so
    that compiling or loading is not in ``loop_seconds``; under ``health.on_loss = "stop"``
    the replays that find the loss step too. The cache is refreshed first if a
    module compiled into the kernel changed (:func:`_refresh_cache`).
    """
    _refresh_cache()
    _episode_kernel(*prep.args, prep.config.steps, False)  # type: ignore[call-arg]
    ipar, det = prep.args[4], prep.args[11]
    if ipar[5] or ipar[3] == SOLVER_PINV or det[T_DI][0]:
        # the fused filter (np.dot, F P Fᵀ), the pseudoinverse (LU, SVD) and the detector's
        # settle (SVD) call numba's BLAS and LAPACK, which import scipy.linalg's Cython
        # bindings at their first call: in the timed loop, unless done here (the ``dmfftc``
        # command's lean numba start-up does not import them, dmfftc.numba_startup)
        importlib.import_module("scipy.linalg.cython_blas")
        importlib.import_module("scipy.linalg.cython_lapack")
    if prep.config.health.on_loss == "stop":  # the replays _run_episode calls in its loop
        loss_step(prep.config, prep.args, 0)  # nothing logged yet: nothing is found


@dataclasses.dataclass
class PreparedEpisode:
    """One episode ready for the compiled loop (:func:`prepare`): its arguments and what the
    :class:`~dmfftc.result.Result` needs. Run it once: the arguments hold its state and logs."""

    config: ScenarioConfig
    controller: DMFFTCController
    times: np.ndarray
    J0: np.ndarray
    args: tuple[Any, ...]
    #: ``"prepared"``, then ``"done"`` after :meth:`run` (``"failed"`` if it raised).
    state: str = dataclasses.field(default="prepared", init=False)

    def load_kernel(self) -> None:
        """Compile this episode's kernel, or load it from numba's cache (:func:`load_kernel`)."""
        self._expect("load_kernel", "prepared")
        load_kernel(self)

    def run(self) -> None:
        """Run every step (the kernel, pausing for the Python rank checks; :func:`_run_episode`).

        Raises:
            ConfigError: The episode has run already (prepare it again).
            InfeasibleError, EstimatorDivergedError, ValueError: as ``simulate_fast``.
        """
        self._expect("run", "prepared")
        self.state = "failed"  # until every step has run
        _run_episode(self)
        self.state = "done"

    def _expect(self, call: str, state: str) -> None:
        if self.state != state:
            raise ConfigError(
                f"PreparedEpisode.{call}() on an episode that is {self.state!r}, not {state!r}: "
                "an episode runs once (its arguments hold the run); call "
                "dmfftc.engine.prepare(config) again for another run"
            )

    def result(self, loop_seconds: float, compile_seconds: float) -> Result:
        """The :class:`~dmfftc.result.Result` once :meth:`run` has run every step.

        Args:
            loop_seconds: The loop's time to report [s].
            compile_seconds: The kernels' compile (or load) time to report [s].

        Raises:
            ConfigError: :meth:`run` has not completed (not called, or it raised).
        """
        self._expect("result", "done")
        if self.config.detect and self.args[11][T_DI][D_OVERFLOW]:  # too many events to keep
            import warnings

            from dmfftc.simulation import simulate

            warnings.warn(
                f"{self.config.name}: more detector events than the compiled loop keeps; "
                "the run was repeated in the readable loop (its loop_seconds are that loop's)",
                RuntimeWarning,
                stacklevel=2,
            )
            return simulate(self.config)
        P, V, locked_tl, limit_tl = self.args[1][:4]
        theta, r_e, command, J_est, residual = self.args[8]
        istate = self.args[7][2]
        sense = self.args[9]
        sensed = not self.config.sensors.ideal
        si = sense[2]
        return Result(config=self.config, t=self.times, theta=theta, command=command, r_d=P,
                      rd_dot=V, r_e=r_e, J_est=J_est, J0=self.J0, residual=residual,
                      locked=locked_tl, speed_limit=limit_tl, loop_seconds=loop_seconds,
                      rejected_measurements=int(istate[REJECTED]),
                      estimator_failures=int(istate[EST_FAILURES]),
                      theta_measured=sense[17] if sensed else theta,
                      r_measured=sense[18] if sensed else r_e,
                      outlier_measurements=int(si[S_OUTLIERS]),
                      stale_measurements=int(si[S_STALE]),
                      runtime_health=runtime_health(self.config, self.args),
                      compile_seconds=compile_seconds,
                      **detection_fields(self.args[11], self.config))  # fmt: skip


def prepare(config: ScenarioConfig) -> PreparedEpisode:
    """Babble, sample the path, build the controller and the kernel's arguments for ``config``.

    The part of :func:`~dmfftc.engine.simulate_fast` before its loop, for a caller that times
    or repeats the loop itself (``benchmarks/``) or runs episodes on its own threads
    (:mod:`dmfftc.batch_pool`)::

        episode = prepare(config)
        episode.load_kernel()  # compile, or load from numba's cache: not the loop's time
        episode.run()  # every step, the GIL released
        result = episode.result(loop_seconds=..., compile_seconds=...)

    Args:
        config: A scenario the engine supports (:func:`~dmfftc.engine_coverage.unsupported_reason`).

    Returns:
        The episode, ready to run once (its arguments hold the run's state and logs).

    Raises:
        ConfigError: ``config`` is not a :class:`~dmfftc.scenario.config.ScenarioConfig`, or
            the engine does not support it (the reason, as ``simulate_fast`` gives it).
    """
    if not isinstance(config, ScenarioConfig):
        raise ConfigError(
            "config must be a ScenarioConfig (dmfftc.get_scenario, dmfftc.load_scenario), got "
            f"{type(config).__name__}"
        )
    reason = unsupported_reason(config)
    if reason is not None:
        raise ConfigError(reason)
    robot = config.robot
    plant = RecordingPlant(robot, config.integrator, task=config.task)
    n, m = plant.n_joints, plant.task_dim
    dt, N = config.dt, config.steps
    times = np.arange(N + 1) * dt
    timeline = fault_timeline(config.schedule(), N, dt)
    locked_tl, limit_tl, gain_tl, changes = (a.copy() for a in timeline)
    est = config.estimator
    vmax = np.array(robot.velocity_limit)
    sensors = config.sensors
    sensed = None if sensors.ideal else SensedPlant(plant, sensors, seed=config.seed)
    probe: Plant = plant if sensed is None else sensed
    meas = probe.reset(np.array(config.theta0))
    samples = babble_samples(
        est.babble_samples, sensors.joint_noise, sensors.position_noise, sensors.camera_rate is None
    )
    J0, meas = motor_babbling(probe, meas, dt, est.babble_step, vmax, est.babble_scheme, samples)
    traj = config.trajectory
    P, V = path_samples(traj.anchored(meas.position) if config.anchor_at_start else traj, N, dt)
    controller = build_controller(config, n, m)
    controller.reset(meas, J0)
    kind, iterations, tol = _solver_settings(controller)
    ea = estimator_arguments(controller.estimator, n, m)

    detector = None
    if config.detect:  # Controller.start: a fresh detector, reset at the start pose
        detector = config.observer.build(n, dt, sensors.joint_noise)
        detector.reset(meas.theta, t0=0.0)
    hist, plant_k = plant.history()
    true = meas if sensed is None else sensed.true_measurement
    assert true is not None
    theta_p, pos = true.theta.copy(), true.position.copy()
    Jh = np.empty((3, m, n))
    Jh[:] = J0 if ea.model is None else controller.estimator.J  # the model's J at θ0
    model = robot if ea.model is None else ea.model  # (the plant's table: a placeholder)
    istate = np.array([plant_k, 0, 0, 0, -1, 0, 0, N + 1], dtype=np.int64)  # N + 1: no hold
    theta, r_e, J_est = np.empty((N + 1, n)), np.empty((N + 1, m)), np.empty((N + 1, m, n))
    command, residual = np.zeros((N + 1, n)), np.zeros(N + 1)
    J_est[0] = J0
    tz = config.integrator == "taylor-zhang"
    fpar = [dt, controller.mu1, controller.beta, ea.mu2, ea.min_speed, tol, ea.alpha, ea.gain]
    fpar += [ea.lam, ea.p_max, ea.p0, ea.qdt, ea.rvar, ea.hessian2, ea.p_hessian]
    fpar.append(controller.damping if isinstance(controller, PseudoinverseController) else 0.0)
    ipar = [ea.order, ea.feedforward, tz, kind, iterations, ea.fused is not None, ea.secant]
    ipar += [ea.at_rest, controller.position_model is not None]  # the latter: open loop
    args = (
        robot.dh_arrays,
        (P, V, locked_tl, limit_tl, gain_tl, changes),
        (controller.theta_lo, controller.theta_hi, controller.vmax),
        np.array(fpar),
        np.array(ipar, dtype=np.int64),
        (
            theta_p,
            hist,
            pos,
            np.zeros(n, bool),
            np.full(n, np.inf),
            np.ones(n),
            *plant.pose_state(),
        ),
        (
            meas.theta.copy(),
            meas.position.copy(),
            np.zeros((3, n)),
            np.zeros((3, m)),
            Jh,
            *ea.stages,
            *ea.state,
            *model.dh_arrays,
            np.empty((n + 1, 4, 4)),
        ),
        (np.zeros(n, bool), np.zeros(2 * n + m), istate, np.array([np.nan]), Jh[0].copy()),
        (theta, r_e, command, J_est, residual),
        sense_arguments(config, sensed, meas, N),
        fused_arguments(ea.fused, n, m),
        detect_arguments(
            detector, config.health.blowup_ratio, controller.J0_norm, controller.rank_tol, n, N
        ),
        objective_arguments(controller.objective, n),
    )
    return PreparedEpisode(config, controller, times, J0, args)


def _rank_check(prep: PreparedEpisode, k: int) -> None:
    """``DMFFTCController.check_rank`` on the estimate of step ``k`` (the controller is idle)."""
    J = prep.args[6][4][0]  # the loop's estimate Ĵ_k (Jh[0])
    prep.controller.check_rank(prep.args[11][T_WANT].copy(), J)


def _run_episode(prep: PreparedEpisode) -> None:
    """Run every step of ``prep`` (the kernel, pausing for the Python rank checks).

    Under ``health.on_loss = "stop"`` the runtime commands zero at the step at which it calls
    the run lost and holds from then on. The loop first runs as under ``continue`` (the same
    steps up to the loss); the loss step is then found in what it logged
    (:func:`~dmfftc.engine_health.loss_step`: the runtime's monitor and motion check), and the
    episode runs again from a copy of its start, holding from that step
    (:func:`_hold_from_loss`). A run that raised (an infeasible task, a diverged estimate)
    after the loss step is the runtime's hold too, not the error.
    """
    start = copy.deepcopy(prep.args) if prep.config.health.on_loss == "stop" else None
    if not _steps(prep, start):
        _hold_from_loss(prep, start, prep.config.steps)


def _steps(prep: PreparedEpisode, start: tuple[Any, ...] | None) -> bool:
    """The kernel's run with its pauses; True if an error after the loss made it hold."""
    k, resume = 0, False
    while True:
        code, k, problem = _episode_kernel(*prep.args, k, resume)  # type: ignore[call-arg]
        if code == DONE:
            return False
        try:
            pause(prep, int(code), k, int(problem))
        except (InfeasibleError, EstimatorDivergedError, ConfigError):
            if _hold_from_loss(prep, start, int(k)):  # the runtime was holding by then
                return True
            raise
        resume = True


def _hold_from_loss(prep: PreparedEpisode, start: tuple[Any, ...] | None, end: int) -> bool:
    """Run ``prep`` again from ``start`` (its arguments before the run; ``None``: not under
    ``on_loss = "stop"``) holding from its loss step before ``end``; whether there was one.
    ``prep`` then holds the new run's arguments."""
    if start is None:
        return False
    k = loss_step(prep.config, prep.args, end)
    if k < 0:
        return False
    start[7][2][HOLD] = k
    again = dataclasses.replace(prep, args=start)
    _steps(again, None)
    prep.args = again.args
    return True


def pause(prep: PreparedEpisode, code: int, k: int, problem: int) -> None:
    """What the kernel returned for at step ``k``: the rank check, or raise its error."""
    if code == BAD_PROBLEM:
        raise_for_problem_code(problem)
    if code == CHART:  # KinematicPlant._measure raises it there
        raise ConfigError(CHART_SINGULAR)
    if code == DIVERGED:
        raise EstimatorDivergedError(
            f"the Jacobian estimate blew up at t = {k * prep.config.dt:.6g} s when the detector's "
            "lock beliefs changed: the estimator diverged; use a filtering estimator on noisy "
            "sensors"
        )
    _rank_check(prep, k)
