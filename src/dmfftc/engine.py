"""The fast engine: the control loop of :func:`dmfftc.simulation.simulate` in one numba call.

:func:`simulate_fast` runs a scenario made of the built-in components (the model-free
controller on the position or the pose task, the baselines on the position task, the
kinematic plant (Euler or Taylor–Zhang) with ideal or declared sensors
(:mod:`dmfftc.engine_sensors`: encoder and camera noise, camera rate and latency, the
runtime's gate and clamp), DS-I/DS-II, Broyden, RLS, Kalman (with or without its
Hessian state), the fused filter (:mod:`dmfftc.engine_fused`: its Hessian state, its
revolute chain and its joint-angle filter of encoder noise too) and the prefilter
(:mod:`dmfftc.engine_estimator`), QP2's built-in objectives, the ``lvi`` and ``exact``
solvers, the known fault
timeline: locks, speed limits, effectiveness, or ``detect = true``, noisy encoders included:
:mod:`dmfftc.engine_detect`) and returns the same
:class:`~dmfftc.result.Result` as :func:`~dmfftc.simulation.simulate` (the tests check 1e-9;
on x86-64 the arrays are equal bit for bit). The loop is one ``@njit(cache=True)`` function
(:mod:`dmfftc.engine_kernel`) calling the package's kernels (:func:`~dmfftc.robot.dh_position`,
:func:`~dmfftc.estimator.zeroing.zeroing_update`, :func:`~dmfftc.controller.assemble_qp`,
:func:`~dmfftc.solver.lvi.lvi_kernel`, :func:`~dmfftc.solver.exact.exact_kernel`), so the
mathematics is written once; it adds the glue of ``DMFFTCController.step`` (rejected
measurements, the fall-back to the last finite estimate, locked joints commanded 0), of the
solver wrappers (warm starts, the exact solver's reset after a failure) and of
``KinematicPlant.step``.

Left in Python: the motor babbling (the readable :func:`~dmfftc.estimator.motor_babbling`, a
few dozen plant steps, through the scenario's :class:`~dmfftc.sensors.SensedPlant`), drawing
the loop's sensor noise from that plant's generators (all at once), the sampling of the
desired path (cached for the built-in path types) and the controller's rank check when the set
of locked joints changes: the kernel pauses there, Python runs the controller's own check (same
SVD, same :class:`~dmfftc.errors.InfeasibleError`) and the kernel resumes.
"""

from __future__ import annotations

import time

from dmfftc.engine_coverage import supports, unsupported_reason
from dmfftc.engine_episode import PreparedEpisode, load_kernel, prepare
from dmfftc.errors import ConfigError, EstimatorDivergedError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.warmup import compiling, warm_readable

__all__ = [
    "ENGINES",
    "PreparedEpisode",
    "load_kernel",
    "prepare",
    "run",
    "simulate_fast",
    "supports",
    "unsupported_reason",
]


def simulate_fast(config: ScenarioConfig) -> Result:
    """Run ``config`` as :func:`dmfftc.simulation.simulate` does, the loop compiled.

    Args:
        config: A scenario made of supported components (see :func:`unsupported_reason`).

    Returns:
        The :class:`~dmfftc.result.Result` of the run. ``loop_seconds`` [s] is the wall time
        of the compiled loop, with the Python rank checks at changes of the locked set and
        without numba's compilation (or loading from its cache) of the kernel.

    Raises:
        ConfigError: A component is not supported by the engine, or a setting is invalid
            (the readable path's checks).
        InfeasibleError: The faults leave a task the free joints cannot serve (the
            controller's check and message).
        ValueError: A QP became malformed (non-finite estimate), as the solvers raise it.
    """
    with compiling() as warm:  # the kernels: compiled, or loaded from numba's cache
        episode = prepare(config)
        episode.load_kernel()
    start = time.perf_counter()
    episode.run()
    loop_seconds = time.perf_counter() - start
    return episode.result(loop_seconds, warm.seconds)


ENGINES = ("auto", "fast", "readable")


def run(config: ScenarioConfig, engine: str = "auto") -> Result:
    """Run ``config`` with the chosen control loop (the results are identical).

    Args:
        config: the scenario.
        engine: ``fast`` (:func:`simulate_fast`; ConfigError if it cannot run the
            scenario), ``readable`` (:func:`dmfftc.simulation.simulate`) or ``auto``
            (fast when :func:`supports` says so, else readable; also readable when the
            Jacobian estimate blows up at a fault change, so that the run is reported
            ``aborted`` by the runtime instead of raising).

    Both loops report the same :attr:`~dmfftc.result.Result.status`: it is computed from
    the logged series (see :mod:`dmfftc.runtime.health`).

    Returns:
        The :class:`~dmfftc.result.Result`; its ``compile_seconds`` [s] is the time spent
        compiling or loading numba's kernels before the loop (the readable loop's kernels
        are warmed by a two-step run of the scenario first), apart from ``loop_seconds``.
    """
    from dmfftc.simulation import simulate

    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    reason = unsupported_reason(config)
    if engine != "readable" and reason is None:
        if engine == "fast":
            return simulate_fast(config)
        try:
            return simulate_fast(config)
        except EstimatorDivergedError:
            # the runtime holds and reports an aborted run; the fused kernel cannot hold
            pass
    if engine == "fast":
        raise ConfigError(f"engine 'fast': {reason}")
    compile_seconds = warm_readable(config)  # apart from the loop's time, as simulate_fast
    result = simulate(config)
    result.compile_seconds = compile_seconds
    return result
