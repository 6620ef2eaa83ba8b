"""Speed of dmfftc's control loop: the fast engine against a plain numba loop run beside it.

The reference is ``benchmarks/reference_loop.py``: a plain, untuned numba loop of paper-B
(forward kinematics, DS-I, the minimum-norm solve of ``[Ĵ; A] θ̇ = d``, the Euler plant); the
readable path and qpsolvers + daqp are further baselines.

Run from the repository root (the package installed, e.g. ``pip install -e .[qp]``)::

    python benchmarks/run.py          # the full table (a few minutes)
    python benchmarks/run.py --quick  # fewer repeats, no cold-start compile (about a minute)
    python benchmarks/run.py --quick --only campaign  # the campaign rows alone

Every number is a median over repeated runs (the machine may be shared and noisy); the load
average is printed before and after. Nothing here is a test: a missed target is reported,
never raised.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_util import (
    FAST_RUN,
    Table,
    cold_compile_seconds,
    dmfftc_command,
    machine_lines,
    median_seconds,
    process_seconds,
)
from coverage_campaign import coverage_rows
from fused_step import FusedController  # the helpers beside this script
from lvi_kernels import lvi_kernel_times
from reference_loop import reference_seconds
from unrolled_kernels import exact_kernel_times

from dmfftc.batch import simulate_many
from dmfftc.campaign import episodes, load_sweep_spec, run_campaign
from dmfftc.controller import assemble_qp
from dmfftc.engine import PreparedEpisode, prepare, simulate_fast
from dmfftc.errors import DmfftcError
from dmfftc.estimator import motor_babbling
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.result import Result
from dmfftc.scenario import ScenarioConfig, get_scenario
from dmfftc.simulation import build_controller, simulate

#: Targets of issue 13 (and issue 6 for the per-iteration and per-call rows).
TARGET_EXACT_LOOP_MS = 15.0
TARGET_EXACT_RATIO = 0.3  # of the plain numba reference loop, same run
TARGET_LVI50_LOOP_MS = 40.0
TARGET_LVI_ITER_US = 0.15
TARGET_STEP_P99_US = 20.0
TARGET_PROCESS_S = 0.6
TARGET_CAMPAIGN_MSTEPS = 2.5
TARGET_NOISY_CAMPAIGN_MSTEPS = 1.0  # 1e-4 m camera noise, fused estimator, detect = true
#: The 1050-episode campaign of the docs.
SWEEP = Path(__file__).resolve().parents[1] / "examples" / "sweep.toml"


def paper_b(solver: str = "exact", iterations: int = 50) -> ScenarioConfig:
    """paper-B (θ3 locked, 20 s at 1 kHz) with ``solver``."""
    return get_scenario("paper-B").with_overrides(solver=solver, iterations=iterations)


def loop_ms(run: Callable[[ScenarioConfig], Result], config: ScenarioConfig, repeats: int) -> float:
    """Median ``loop_seconds`` [ms] of ``repeats`` warm runs."""
    run(config)  # warm: compile or load every kernel
    return 1e3 * statistics.median(run(config).loop_seconds for _ in range(repeats))


def loop_thread_times(
    config: ScenarioConfig, repeats: int, warm: bool = True
) -> tuple[list[float], PreparedEpisode]:
    """CPU times [s] of this thread in ``repeats`` compiled loops of ``config``, and the last
    run's episode (its ``result(...)`` gives the run's arrays).

    As ``loop_seconds`` (the engine's own ``prepare`` and ``PreparedEpisode.run``, compilation
    outside), timed by ``time.thread_time``: on a machine shared with other work the wall
    time also counts the time the thread waited for a core. ``warm = False``: the caller
    has run ``config`` already (its kernels are loaded).
    """
    if warm:
        simulate_fast(config)  # compile or load every kernel
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    times = []
    for _ in range(repeats):
        prep = prepare(config)
        start = time.thread_time()
        prep.run()
        times.append(time.thread_time() - start)
    return times, prep


def loop_cpu_ms(config: ScenarioConfig, repeats: int, warm: bool = True) -> float:
    """Median CPU time [ms] of this thread in the compiled loop of ``config``
    (:func:`loop_thread_times`)."""
    return 1e3 * statistics.median(loop_thread_times(config, repeats, warm)[0])


def loop_verdict(table: Table, label: str, ms: float, ref_ms: float) -> str:
    """The paper-B loop goal of ``label`` (``exact`` or ``lvi×50``) against ``ms`` [ms]."""
    if label == "exact":
        return table.verdict(
            ms <= TARGET_EXACT_LOOP_MS and ms / ref_ms <= TARGET_EXACT_RATIO,
            f"target ≤ {TARGET_EXACT_LOOP_MS:g} ms and ≤ {TARGET_EXACT_RATIO}× the reference",
        )
    return table.verdict(ms <= TARGET_LVI50_LOOP_MS, f"target ≤ {TARGET_LVI50_LOOP_MS:g} ms")


def cpu_rows(table: Table, repeats: int) -> None:
    """paper-B loops by CPU time: the reference, exact and lvi×50 in alternating rounds."""
    table.section(
        "paper-B control loop by CPU time of the loop's thread (`time.thread_time`), "
        f"median of {repeats} alternating rounds"
    )
    configs = {"exact": paper_b(), "lvi×50": paper_b("lvi", 50)}
    ref: list[float] = []
    fast: dict[str, list[float]] = {label: [] for label in configs}
    for _ in range(repeats):
        ref.append(1e3 * reference_seconds(paper_b(), 1, time.thread_time)[0])
        for label, config in configs.items():
            fast[label].append(loop_cpu_ms(config, 1))
    r = statistics.median(ref)
    table.row("plain numba reference loop", f"{r:.1f} ms")
    for label, values in fast.items():
        f = statistics.median(values)
        verdict = loop_verdict(table, label, f, r)
        table.row(
            f"{label}: fast loop / reference", f"{f:.1f} ms = {f / r:.2f}× the reference", verdict
        )


def controller_latency_us(
    config: ScenarioConfig, calls: int, fused: bool = False, compiled: bool = True
) -> tuple[float, float, np.ndarray]:
    """Median and 99th percentile [µs] of the controller's ``step`` called from Python.

    Args:
        config: The scenario (its controller, plant, path and faults).
        calls: Number of timed calls (one per control instant, wrapping around the episode).
        fused: Time the one-dispatch prototype of ``benchmarks/fused_step.py`` instead of
            ``DMFFTCController.step``.
        compiled: ``DMFFTCController.compiled`` (False: the step in Python, kernel by kernel,
            the baseline of :mod:`dmfftc.controller_step`).

    Returns:
        ``(median, p99, commands)``, the commands [rad/s] as a (calls, n) array.
    """
    robot = config.robot
    plant = KinematicPlant(robot, config.integrator)
    meas = plant.reset(np.array(config.theta0))
    est = config.estimator
    J0, meas = motor_babbling(
        plant, meas, config.dt, est.babble_step, np.array(robot.velocity_limit), est.babble_scheme
    )
    times = np.arange(config.steps + 1) * config.dt
    P, V = config.trajectory.anchored(meas.position).sample(times)
    locked, limit, gain = config.schedule().timeline(times)
    controller = build_controller(config, robot.n, 3)
    controller.reset(meas, J0)
    controller.compiled = compiled
    stepper = FusedController(controller) if fused else controller
    plant.set_faults(locked[0], limit[0], gain[0])
    lat = np.empty(calls)
    commands = np.empty((calls, robot.n))
    clock = time.perf_counter_ns
    for i in range(calls):
        k = i % config.steps
        t0 = clock()
        cmd = stepper.step(meas, P[k], V[k], locked[k], limit[k])
        lat[i] = clock() - t0
        commands[i] = cmd
        meas = plant.step(cmd, config.dt)
    return float(np.median(lat)) / 1e3, float(np.percentile(lat, 99)) / 1e3, commands


def exact_kernel_row(table: Table, repeats: int) -> None:
    """The exact kernel alone on paper-B's QPs: the unrolled common call against the loops."""
    qps = rebuild_qps(simulate_fast(paper_b("exact")))
    times, same = exact_kernel_times(qps, repeats)
    per = {name: 1e9 * t / len(qps) for name, t in times.items()}
    table.row(
        "exact kernel alone on paper-B's QPs (CPU time): `exact_kernel` / `exact_kernel_loops`",
        f"{1e3 * times['unrolled']:.1f} ms ({per['unrolled']:.0f} ns per QP) = "
        f"{times['unrolled'] / times['loops']:.2f}× the loops ({1e3 * times['loops']:.1f} ms, "
        f"{per['loops']:.0f} ns); same x: {'yes' if same else 'NO'}",
    )


def lvi_kernel_row(table: Table, repeats: int) -> None:
    """The lvi×50 kernel alone on paper-B's QPs: unrolled (what runs) against the loops."""
    qps = rebuild_qps(simulate_fast(paper_b("lvi", 50)))
    times, same = lvi_kernel_times(qps, 50, repeats)
    per = {name: 1e9 * t / (50 * len(qps)) for name, t in times.items()}
    table.row(
        "lvi×50 kernel alone on paper-B's QPs (CPU time): unrolled `lvi_kernel` / its loops",
        f"{1e3 * times['unrolled']:.1f} ms ({per['unrolled']:.0f} ns per iteration) = "
        f"{times['unrolled'] / times['loops']:.2f}× the loops ({1e3 * times['loops']:.1f} ms, "
        f"{per['loops']:.0f} ns); same iterates: {'yes' if same else 'NO'}",
    )


def rebuild_qps(result: Result) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The QP2 instances ``(C, d, lower, upper)`` the controller solved at each step."""
    config = result.config
    robot, ctrl = config.robot, config.controller
    lo_lim, hi_lim, vmax = (np.array(v) for v in (robot.lower, robot.upper, robot.velocity_limit))
    qps: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for k in range(result.steps):
        locked = result.locked[k]
        C = np.zeros((3 + int(locked.sum()), robot.n))
        C[np.arange(3, C.shape[0]), np.flatnonzero(locked)] = 1.0
        d, lo, hi = np.zeros(C.shape[0]), np.empty(robot.n), np.empty(robot.n)
        assemble_qp(
            result.J_est[k + 1],
            locked,
            result.r_d[k],
            result.rd_dot[k],
            result.r_e[k],
            result.theta[k],
            ctrl.mu1,
            ctrl.beta,
            lo_lim,
            hi_lim,
            vmax,
            result.speed_limit[k],
            C,
            d,
            lo,
            hi,
        )
        qps.append((C, d, lo, hi))
    return qps


def qpsolvers_rows(table: Table, exact: Result, repeats: int) -> None:
    """The same QPs solved per step by qpsolvers + daqp from Python (if installed)."""
    try:
        import qpsolvers
    except ImportError:
        table.row("qpsolvers + daqp baseline", "not installed (pip install -e .[qp])")
        return
    if "daqp" not in qpsolvers.available_solvers:
        table.row("qpsolvers + daqp baseline", "daqp not installed")
        return
    qps = rebuild_qps(exact)
    eye, zero = np.eye(exact.theta.shape[1]), np.zeros(exact.theta.shape[1])

    def solve_all() -> float:
        worst = 0.0
        for k, (C, d, lo, hi) in enumerate(qps):
            x = qpsolvers.solve_qp(eye, zero, A=C, b=d, lb=lo, ub=hi, solver="daqp")
            worst = max(worst, float(np.max(np.abs(x - exact.command[k]))))
        return worst

    worst = solve_all()
    total = median_seconds(solve_all, repeats)
    n = len(qps)
    table.row(
        "qpsolvers+daqp, same QPs, loop from Python",
        f"{1e3 * total:.0f} ms ({1e6 * total / n:.1f} µs per QP; "
        f"largest difference to the exact solver {worst:.1e} rad/s)",
    )
    readable = loop_ms(simulate, paper_b("qpsolvers:daqp"), max(1, repeats // 2))
    table.row("readable loop with solver qpsolvers:daqp", f"{readable:.0f} ms")


def campaign_rows(table: Table, limit: int | None) -> None:
    """``examples/sweep.toml`` (1050 episodes of 20 s): threads in one process, then processes."""
    spec = load_sweep_spec(SWEEP)
    total = len(episodes(spec)) if limit is None else limit
    steps = round(spec.duration / 0.001) if spec.duration else paper_b().steps
    table.section(f"campaign `examples/sweep.toml`, {total} episodes of {steps} steps, 2 cores")
    walls = {}
    kept: list[dict[str, str]] = []
    for label, threads in (("threads (one process)", True), ("2 processes", False)):
        with tempfile.TemporaryDirectory() as out:
            # two episodes first, so that a cold numba cache compiles outside the timed run
            # (the worker processes load the kernels again: that load is in their wall time)
            run_campaign(
                spec, Path(out) / "warm", workers=2, progress=False, limit=2, threads=threads
            )
            start = time.perf_counter()
            rows = run_campaign(
                spec, Path(out) / "run", workers=2, progress=False, limit=limit, threads=threads
            )
            walls[label] = wall = time.perf_counter() - start
            rate = len(rows) * steps / wall / 1e6
            kept = rows if threads else kept  # the threaded rows, for their episode times
        met = table.verdict(
            rate >= TARGET_CAMPAIGN_MSTEPS, f"target ≥ {TARGET_CAMPAIGN_MSTEPS} M/s"
        )
        table.row(
            f"{label}: episode-steps per second",
            f"{rate:.2f} M/s ({wall:.1f} s, {len(rows)} rows)",
            met if threads else "",
        )
    a, b = walls.values()
    table.row("threads / processes wall time", f"{a / b:.2f}×")
    episode_time_rows(table, kept)
    configs = [ep.config(spec.base_config(), spec) for ep in episodes(spec)[: len(kept)]]
    start = time.perf_counter()
    simulate_many(configs, threads=2)
    wall = time.perf_counter() - start
    table.row(
        "the same episodes through `simulate_many` (2 threads; no rows, files or planning)",
        f"{len(configs) * steps / wall / 1e6:.2f} M/s ({wall:.1f} s)",
    )
    planning_rows(table, spec)


def episode_time_rows(table: Table, rows: list[dict[str, str]]) -> None:
    """The rows' ``seconds`` (each episode's time on its thread) by status, and the tail."""
    by: dict[str, list[float]] = {}
    for row in rows:
        by.setdefault(row["status"], []).append(float(row["seconds"]))
    total = sum(sum(v) for v in by.values())
    for status, values in sorted(by.items()):
        table.row(
            f"{status}: episode time (the rows' `seconds`), sum / median / max",
            f"{sum(values):.1f} s / {1e3 * statistics.median(values):.1f} ms / "
            f"{1e3 * max(values):.0f} ms ({len(values)} episodes)",
        )
    slow = [x for v in by.values() for x in v if x > 0.05]
    table.row(
        "episodes above 50 ms: count, their share of the episode time",
        f"{len(slow)}, {sum(slow):.1f} of {total:.1f} s ({100 * sum(slow) / total:.0f} %)",
    )


def planning_rows(table: Table, spec: Any) -> None:
    """CPU time of planning the campaign (``episodes``), whatever ``limit``, and its parts."""
    import json

    from dmfftc.scenario.dump import scenario_to_dict

    planned, times = [], []
    for _ in range(3):
        start = time.process_time()
        planned = episodes(spec)
        times.append(time.process_time() - start)
    base = spec.base_config()
    start = time.process_time()
    configs = [ep.config(base, spec) for ep in planned]
    built = time.process_time()
    docs = [scenario_to_dict(c) for c in configs]
    dumped = time.process_time()
    for doc in docs:
        json.dumps(doc, sort_keys=True, allow_nan=True, separators=(",", ":"))
    end = time.process_time()
    table.row(
        f"planning: `episodes(spec)`, all {len(planned)} episodes (run before any limit)",
        f"{statistics.median(times):.2f} s: configurations {built - start:.2f} s, scenario "
        f"documents {dumped - built:.2f} s, their JSON {end - dumped:.2f} s (CPU, median of 3)",
    )


def campaign_episode_rows(table: Table, count: int) -> None:
    """CPU time of the compiled loop of the first ``count`` episodes of the sweep, by status.

    For the lost episodes, also how many of their QPs the exact solver does not solve (the
    rebuilt QPs solved again in order by :class:`~dmfftc.solver.ExactSolver`, warm started
    as in the loop; most are certified infeasible): those solves start cold (after a failed
    call the warm start is dropped) and their command is the iterate at which the
    certificate fires, not a unique solution, so a cheaper iteration changes the lost
    episodes' rows (docs/performance.md, "The exact solver's first step").
    """
    import warnings

    from dmfftc.solver import ExactSolver

    spec = load_sweep_spec(SWEEP)
    base = spec.base_config()
    table.section(f"campaign episodes one by one: CPU time of the loop, first {count} episodes")
    cpu: dict[str, list[float]] = {"ok": [], "tracking_lost": []}
    infeasible: list[float] = []
    raised = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for ep in episodes(spec)[:count]:
            config = ep.config(base, spec)
            try:
                result = simulate_fast(config)  # warm, and the status
            except DmfftcError:  # e.g. a rank-deficient lock (InfeasibleError): as a sweep row
                raised += 1
                continue
            cpu.setdefault(result.status, []).append(loop_cpu_ms(config, 3, warm=False))
            if result.status == "tracking_lost" and len(infeasible) < 2:
                solver = ExactSolver()
                failed = 0
                for C, d, lo, hi in rebuild_qps(result):
                    solver.solve(C, d, lo, hi)
                    failed += not solver.converged
                infeasible.append(failed / result.steps)
    for status, values in cpu.items():
        if values:
            table.row(
                f"{status}: loop CPU per episode, median (min–max)",
                f"{statistics.median(values):.1f} ms ({min(values):.1f}–{max(values):.1f}; "
                f"{len(values)} episodes)",
            )
    if raised:
        table.row("episodes that raised (not timed)", str(raised))
    if infeasible:
        shares = ", ".join(f"{100 * f:.0f} %" for f in infeasible)
        table.row("lost episodes: share of QPs not solved (infeasible or not converged)", shares)


def noisy_campaign_configs(limit: int) -> tuple[list[ScenarioConfig], list[ScenarioConfig]]:
    """The first ``limit`` episodes of the sweep noisy and detected, and as the sweep has them.

    Noisy: σr = 1e-4 m, ``estimator = "auto"`` (the fused filter), ``detect = true``, the
    episode's seed.
    """
    spec = load_sweep_spec(SWEEP)
    base = spec.base_config()

    def noisy(ep: Any) -> ScenarioConfig:
        cfg = ep.config(base, spec)
        sensors = dataclasses.replace(cfg.sensors, position_noise=1e-4)
        return dataclasses.replace(cfg, sensors=sensors, seed=ep.seed, detect=True).with_overrides(
            estimator="auto"  # the fused filter on noisy sensors
        )

    chosen = episodes(spec)[:limit]
    return [noisy(ep) for ep in chosen], [ep.config(base, spec) for ep in chosen]


def noisy_campaign_rows(table: Table, limit: int, repeats: int = 3) -> None:
    """The first ``limit`` episodes of ``examples/sweep.toml``: σr = 1e-4 m, fused, detected.

    The controller is not told the locks (``detect = true``: the observer and detector find
    them online). One :func:`~dmfftc.batch.simulate_many` call (compiled, both cores; median
    of ``repeats``) beside the same episodes on ideal sensors with the locks known (the
    campaign's own setting) and the readable loop on the first two episodes (one
    process), steps per second each.
    """
    import warnings

    configs, ideal = noisy_campaign_configs(limit)
    steps = configs[0].steps
    table.section(
        f"noisy campaign: {limit} episodes of `examples/sweep.toml`, σr = 1e-4 m, fused, "
        f"detect = true, {steps} steps each"
    )

    def wall(batch: list[ScenarioConfig]) -> tuple[float, list[Any]]:
        start = time.perf_counter()
        out = simulate_many(batch)
        return time.perf_counter() - start, out

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(configs[:2])  # compile or load the kernels first
        simulate_many(ideal[:2])
        walls, ideal_walls = [], []
        for _ in range(repeats):  # alternating, so that both see the same load
            w, out = wall(configs)
            walls.append(w)
            ideal_walls.append(wall(ideal)[0])
        t0 = time.perf_counter()
        for cfg in configs[:2]:
            simulate(cfg)
        readable = (time.perf_counter() - t0) / 2
    failed = sum(isinstance(o, Exception) for o in out)
    found = sum(
        1
        for o, cfg in zip(out, configs, strict=True)
        if not isinstance(o, Exception)
        and {e.joint for e in o.detections if e.kind == "locked"}
        >= {j for f in cfg.faults for j in f.joints}
    )
    rate = len(configs) * steps / statistics.median(walls) / 1e6
    ideal_rate = len(ideal) * steps / statistics.median(ideal_walls) / 1e6
    met = table.verdict(
        rate >= TARGET_NOISY_CAMPAIGN_MSTEPS, f"target ≥ {TARGET_NOISY_CAMPAIGN_MSTEPS} M/s"
    )
    table.row(
        f"compiled (`simulate_many`, both cores), median of {repeats}: episode-steps per second",
        f"{rate:.3f} M/s ({statistics.median(walls):.1f} s, {failed} failed, "
        f"every lock found in {found})",
        met,
    )
    table.row(
        "the same episodes ideal, locks known (`simulate_many`, beside it)",
        f"{ideal_rate:.3f} M/s (noisy detected / ideal: {rate / ideal_rate:.2f}×)",
    )
    table.row("readable loop, one process", f"{steps / readable / 1e6:.3f} M/s")
    table.row("compiled / readable (steps per second)", f"{rate / (steps / readable / 1e6):.1f}×")


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, no cold compile")
    parser.add_argument(
        "--only",
        choices=("campaign",),
        help="only these rows: 'campaign' runs the campaign, episode, noisy- and "
        "coverage-campaign rows",
    )
    args = parser.parse_args(argv)
    quick = args.quick
    slow_reps, fast_reps = (2, 5) if quick else (5, 21)
    calls = 5_000 if quick else 20_000
    processes, episodes = (3, 10) if quick else (5, 50)

    print("# dmfftc benchmark" + (" (--quick)" if quick else ""))
    print()
    for line in machine_lines():
        print(line)
    print()
    table = Table()
    steps = paper_b().steps
    if args.only == "campaign":
        campaign_rows(table, limit=100 if quick else None)
        campaign_episode_rows(table, 6 if quick else 20)
        noisy_campaign_rows(table, limit=10 if quick else 100)
        coverage_rows(table, limit=10 if quick else 40)
        table.print()
        print()
        for line in machine_lines(load_only=True):
            print(line)
        return 0

    table.section("paper-B control loop (20 s at 1 kHz, 20 000 steps), median loop_seconds")
    ref_s, ref_err = reference_seconds(paper_b(), fast_reps)
    ref = 1e3 * ref_s
    table.row(
        "plain numba reference loop (`benchmarks/reference_loop.py`)",
        f"{ref:.1f} ms (final error {1e3 * ref_err:.2g} mm)",
    )
    for label, config in (("exact", paper_b()), ("lvi×50", paper_b("lvi", 50))):
        slow = loop_ms(simulate, config, slow_reps)
        fast = loop_ms(simulate_fast, config, fast_reps)
        verdict = loop_verdict(table, label, fast, ref)
        table.row(
            f"{label}: fast `simulate_fast` / reference; readable `simulate`",
            f"{fast:.1f} ms = {fast / ref:.2f}× the reference; readable {slow:.0f} ms "
            f"({slow / fast:.0f}× the fast loop)",
            verdict,
        )

    cpu_rows(table, fast_reps)

    t1 = loop_ms(simulate_fast, paper_b("lvi", 1), fast_reps)
    t200 = loop_ms(simulate_fast, paper_b("lvi", 200), fast_reps)
    per_iter = 1e3 * (t200 - t1) / (steps * 199)
    table.row(
        "lvi, time per iteration in the fast loop ((t200 − t1) / (steps × 199))",
        f"{per_iter:.3f} µs (loop {t1:.1f} ms at 1, {t200:.0f} ms at 200 iterations)",
        table.verdict(per_iter <= TARGET_LVI_ITER_US, f"target ≤ {TARGET_LVI_ITER_US} µs"),
    )
    lvi_kernel_row(table, fast_reps)
    exact_kernel_row(table, fast_reps)

    table.section(f"DMFFTCController.step called from Python, {calls} calls")
    for label, config in (("exact", paper_b()), ("lvi×50", paper_b("lvi", 50))):
        controller_latency_us(config, 500)  # warm
        med, p99, commands = controller_latency_us(config, calls)
        table.row(
            f"{label}: median / p99",
            f"{med:.1f} µs / {p99:.1f} µs",
            table.verdict(p99 <= TARGET_STEP_P99_US, f"target p99 ≤ {TARGET_STEP_P99_US:g} µs"),
        )
        if label == "exact":
            exact_commands = commands
    # the baseline beside it: the same step in Python, kernel by kernel (compiled = False);
    # alternating rounds, medians of the rounds' medians
    meds: dict[bool, list[float]] = {True: [], False: []}
    p99s: dict[bool, list[float]] = {True: [], False: []}
    same = True
    for _ in range(3):
        for compiled in (True, False):
            controller_latency_us(paper_b(), 300, compiled=compiled)  # warm
            med, p99, commands = controller_latency_us(paper_b(), calls, compiled=compiled)
            meds[compiled].append(med)
            p99s[compiled].append(p99)
            same = same and np.array_equal(commands, exact_commands)
    cm, pm = statistics.median(meds[True]), statistics.median(meds[False])
    cp, pp = statistics.median(p99s[True]), statistics.median(p99s[False])
    table.row(
        "exact: compiled step (`dmfftc.controller_step`) / the step in Python, median / p99",
        f"{cm:.1f} / {cp:.1f} µs against {pm:.1f} / {pp:.1f} µs ({cm / pm:.2f}× the median; "
        f"3 alternating rounds; same commands: {'yes' if same else 'NO'})",
    )
    controller_latency_us(paper_b(), 500, fused=True)  # warm
    med, p99, commands = controller_latency_us(paper_b(), calls, fused=True)
    agree = float(np.max(np.abs(commands - exact_commands)))
    table.row(
        "exact, prototype, all the glue in one kernel (`benchmarks/fused_step.py`): median / p99",
        f"{med:.1f} µs / {p99:.1f} µs (commands agree to {agree:.1e} rad/s)",
        table.verdict(p99 <= TARGET_STEP_P99_US, "without the Python checks and bookkeeping"),
    )

    table.section(f"whole process, warm numba cache, median of {processes}")
    run_b = process_seconds([*dmfftc_command(), "run", "paper-B"], processes)
    table.row(
        "`dmfftc run paper-B` (the fast engine, as `--engine auto` picks it)",
        f"{run_b:.2f} s",
        table.verdict(run_b <= TARGET_PROCESS_S, f"target ≤ {TARGET_PROCESS_S} s"),
    )
    slow_b = process_seconds(
        [*dmfftc_command(), "run", "paper-B", "--engine", "readable"], processes
    )
    table.row("`dmfftc run paper-B --engine readable`", f"{slow_b:.2f} s")
    fast_b = process_seconds([sys.executable, "-c", FAST_RUN], processes)
    table.row("the same run through `simulate_fast` (`python -c`, see docs)", f"{fast_b:.2f} s")
    imp = process_seconds([sys.executable, "-c", "import dmfftc"], processes)
    table.row("`python -c 'import dmfftc'`", f"{imp:.2f} s")

    table.section("baselines")
    exact = simulate_fast(paper_b())
    qpsolvers_rows(table, exact, 1 if quick else 3)

    table.section(f"fast engine over {episodes} paper-B episodes (exact)")
    config = paper_b()
    simulate_fast(config)
    start = time.perf_counter()
    loops = [
        simulate_fast(dataclasses.replace(config, name=f"sweep-{i}")).loop_seconds
        for i in range(episodes)
    ]
    wall = time.perf_counter() - start
    table.row(
        "episode-steps per second, one `simulate_fast` call after another",
        f"{episodes * steps / wall / 1e6:.2f} M/s ({1e3 * wall / episodes:.1f} ms/episode)",
    )
    table.row(
        "episode-steps per second, loop only", f"{episodes * steps / sum(loops) / 1e6:.2f} M/s"
    )
    simulate_many([config, config])  # warm
    start = time.perf_counter()
    simulate_many([dataclasses.replace(config, name=f"b-{i}") for i in range(episodes)])
    wall = time.perf_counter() - start
    table.row(
        f"episode-steps per second, `simulate_many` ({numba.get_num_threads()} threads, one call)",
        f"{episodes * steps / wall / 1e6:.2f} M/s ({1e3 * wall / episodes:.1f} ms/episode)",
    )
    traj = config.trajectory.anchored(exact.r_e[0])
    sample = median_seconds(lambda: traj.sample(exact.t), 3)
    table.row("path sampling (Eq. 67, 20 001 instants, once per run)", f"{1e3 * sample:.0f} ms")

    campaign_rows(table, limit=100 if quick else None)
    campaign_episode_rows(table, 6 if quick else 20)
    noisy_campaign_rows(table, limit=10 if quick else 100)
    coverage_rows(table, limit=10 if quick else 40)

    if not quick:
        table.section("cold start: first call with an empty numba cache (NUMBA_CACHE_DIR)")
        table.row(
            "`simulate_fast` (compiles the package kernels and the fused loop)",
            f"{cold_compile_seconds('simulate_fast'):.1f} s",
        )
        table.row(
            "`simulate` (compiles the package kernels)", f"{cold_compile_seconds('simulate'):.1f} s"
        )
    table.print()
    print()
    for line in machine_lines(load_only=True):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
