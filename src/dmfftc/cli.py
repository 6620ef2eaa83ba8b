"""The ``dmfftc`` command line: ``list``, ``run``, ``reproduce``.

Errors in the input print one line (``dmfftc: error: ...``) and exit with code 2;
outputs are written to a temporary folder and moved into place only when
complete, so a failed command leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from dmfftc.errors import ConfigError, DmfftcError
from dmfftc.scenario.config import CONTROLLER_KINDS, PLANT_KINDS

__all__ = ["main"]


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got '{text}'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {v}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got '{text}'") from None
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def _nonnegative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got '{text}'") from None
    if not (v >= 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dmfftc",
        description="Model-free fault-tolerant tracking control of redundant manipulators.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list scenarios, solvers, estimators and robots")

    run = sub.add_parser("run", help="run one scenario (a name or a .toml file)")
    run.add_argument("scenario", help="scenario name (see 'dmfftc list') or path of a .toml file")
    run.add_argument(
        "--controller", choices=CONTROLLER_KINDS, help="controller (overrides the scenario's)"
    )
    run.add_argument("--solver", help="QP solver (overrides the scenario's)")
    run.add_argument("--iterations", type=_positive_int, help="lvi iterations per step")
    run.add_argument("--estimator", help="Jacobian estimator: ds1, ds2, broyden, kalman, rls")
    run.add_argument("--duration", type=_positive_float, help="task duration [s]")
    run.add_argument("--plant", choices=PLANT_KINDS, help="simulated robot (default: kinematic)")
    run.add_argument(
        "--joint-noise",
        type=_nonnegative_float,
        metavar="RAD",
        help="encoder noise σ [rad] (Gaussian, seeded)",
    )
    run.add_argument(
        "--position-noise",
        type=_nonnegative_float,
        metavar="M",
        help="end-effector measurement noise σ [m] (Gaussian, seeded)",
    )
    run.add_argument("--seed", type=int, help="seed of the sensor noise")
    run.add_argument(
        "--detect",
        action="store_true",
        help="do not tell the controller about faults: detect them online (Sec. V)",
    )
    run.add_argument(
        "--engine",
        choices=("auto", "fast", "readable"),
        default="auto",
        help="control loop: the fused numba engine (fast), the readable "
        "Python loop, or fast when it supports the scenario (default)",
    )
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument(
        "--video",
        type=Path,
        metavar="FILE",
        help="write a video of the run (.mp4 with ffmpeg, else .gif)",
    )
    run.add_argument("--out", type=Path, help="save the time series, summary and figures here")

    cmp_ = sub.add_parser(
        "compare", help="one scenario under several controllers/estimators/solvers"
    )
    cmp_.add_argument("scenario", help="scenario name or .toml file")
    cmp_.add_argument(
        "--controllers",
        default="model-free",
        help="comma-separated: model-free, model-based, model-based-open, "
        "pseudoinverse, pseudoinverse-open (default: model-free)",
    )
    cmp_.add_argument(
        "--estimators",
        default=None,
        help="comma-separated estimator names (default: the scenario's)",
    )
    cmp_.add_argument(
        "--solvers",
        default=None,
        help="comma-separated solver names; lvi:N for N iterations (default: the scenario's)",
    )
    cmp_.add_argument("--duration", type=_positive_float, help="task duration [s]")
    cmp_.add_argument("--out", type=Path, help="save compare.csv, compare.md, errors.png here")

    sw = sub.add_parser("sweep", help="a fault campaign from a spec file (resumable)")
    sw.add_argument("spec", type=Path, help="campaign spec (.toml)")
    sw.add_argument("--out", type=Path, help="results folder (default: ./<spec name>)")
    sw.add_argument(
        "--jobs",
        type=_positive_int,
        help="local workers: numba threads in one process when the fast engine runs every "
        "episode, else processes (default: one per core)",
    )
    sw.add_argument(
        "--workers", type=_positive_int, help="start a local Dask cluster with this many workers"
    )
    sw.add_argument("--scheduler", help="address of a running Dask scheduler to join")
    sw.add_argument("--limit", type=_positive_int, help="run at most this many new episodes")
    sw.add_argument(
        "--chunk",
        type=_positive_int,
        default=10,
        help="episodes per task (and per write to the results; default 10)",
    )
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")

    rep = sub.add_parser("reproduce", help="run every paper scenario and write a report")
    rep.add_argument(
        "--out",
        type=Path,
        default=Path("dmfftc-report"),
        help="report folder (default: ./dmfftc-report)",
    )
    rep.add_argument(
        "--iterations", type=_positive_int, default=50, help="lvi iterations per step (default: 50)"
    )
    rep.add_argument("--no-figures", action="store_true", help="skip the figures")
    sub.add_parser(
        "warmup",
        help="compile the numba kernels now (or load them from the cache) and say how long it took",
    )
    return p


def _cmd_warmup() -> int:
    from dmfftc.warmup import warmup

    start = time.perf_counter()
    warmup(sys.stdout)
    print(f"warm-up done in {time.perf_counter() - start:.1f} s (numba's cache is now warm)")
    return 0


def _atomic_dir(target: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` and move what it wrote into ``target`` only if it succeeded."""
    target = target.resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        write(tmp)
        target.mkdir(exist_ok=True)
        for item in sorted(tmp.rglob("*")):
            dest = target / item.relative_to(tmp)
            if item.is_dir():
                dest.mkdir(exist_ok=True)
            else:
                os.replace(item, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _cmd_list() -> int:
    from dmfftc.estimator import available_estimators
    from dmfftc.robot import available_robots
    from dmfftc.scenario import SCENARIOS
    from dmfftc.solver import available_solvers

    print("scenarios:")
    for name, make in SCENARIOS.items():
        print(f"  {name:10s} {make().description}")
    print("solvers:    " + ", ".join(available_solvers()))
    print("estimators: " + ", ".join(available_estimators()))
    print("robots:     " + ", ".join(available_robots()))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from dmfftc.engine import run
    from dmfftc.result import _jsonable
    from dmfftc.scenario import load_scenario
    from dmfftc.simulation import build_controller
    from dmfftc.task import task_dim

    config = load_scenario(args.scenario).with_overrides(
        controller=args.controller,
        solver=args.solver,
        iterations=args.iterations,
        estimator=args.estimator,
        duration=args.duration,
        plant=args.plant,
        joint_noise=args.joint_noise,
        position_noise=args.position_noise,
        seed=args.seed,
        detect=True if args.detect else None,
    )
    # fail on unknown names and options before the run, not after it
    build_controller(config, config.robot.n, task_dim(config.task))
    result = run(config, args.engine)
    if args.out is not None:

        def write(tmp: Path) -> None:
            from dmfftc.animation import plot_stroboscopic

            result.save(tmp)
            result.plot(tmp)
            plot_stroboscopic(result).savefig(tmp / "stroboscopic.png", dpi=110)

        _atomic_dir(args.out, write)
    video = None
    if args.video is not None:
        from dmfftc.animation import save_video

        video = save_video(result, args.video)
    if args.json:
        print(json.dumps(_jsonable(result.to_dict())))
    else:
        print(result.summary())
        if args.out is not None:
            print(f"  saved to {args.out}")
    if video is not None:
        print(f"  video: {video}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _split(text: str | None, default: str) -> list[str]:
    items = [s.strip() for s in (text or default).split(",") if s.strip()]
    return items or [default]


def _cmd_compare(args: argparse.Namespace) -> int:
    from dmfftc.compare import CompareRow, compare, markdown_table, plot_overlay, write_table
    from dmfftc.scenario import load_scenario

    base = load_scenario(args.scenario).with_overrides(duration=args.duration)
    default_solver = (
        f"lvi:{base.controller.iterations}"
        if base.controller.solver == "lvi"
        else base.controller.solver
    )

    def progress(row: CompareRow) -> None:
        print(
            f"  {row.label:28s} RMSE {row.rmse_mm:.3g} mm, max {row.max_error_mm:.3g} mm, "
            f"{row.step_us:.1f} µs/step",
            file=sys.stderr,
            flush=True,
        )

    rows, results = compare(
        base,
        controllers=_split(args.controllers, "model-free"),
        estimators=_split(args.estimators, base.estimator.kind),
        solvers=_split(args.solvers, default_solver),
        progress=progress,
    )
    print(markdown_table(rows))
    if args.out is not None:

        def write(tmp: Path) -> None:
            write_table(rows, tmp, base.name)
            plot_overlay(results, [r.label for r in rows]).savefig(tmp / "errors.png", dpi=110)

        _atomic_dir(args.out, write)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from dmfftc.campaign import (
        episodes,
        load_sweep_spec,
        plot_rmse_by_subset,
        run_campaign,
        summarize,
        write_summary,
    )

    spec = load_sweep_spec(args.spec)
    if args.scheduler is not None and args.workers is not None:
        raise ConfigError("give --scheduler (join a cluster) or --workers (start one), not both")
    total = len(episodes(spec))  # validates the whole campaign before anything runs
    out: Path = args.out if args.out is not None else Path(spec.name)
    print(f"{spec.name}: {total} episodes -> {out / 'episodes.csv'}", file=sys.stderr)
    start = time.perf_counter()
    rows = run_campaign(
        spec,
        out,
        workers=args.jobs,
        scheduler=args.scheduler,
        dask_workers=args.workers,
        progress=not args.no_progress,
        limit=args.limit,
        chunk_size=args.chunk,
    )
    elapsed = time.perf_counter() - start
    summary = summarize(rows)
    write_summary(summary, out)
    plot_rmse_by_subset(rows).savefig(out / "rmse_by_subset.png", dpi=110)
    ok = sum(r["success"] == "True" for r in rows)
    print(
        f"{len(rows)}/{total} episodes, {ok} succeeded; {elapsed:.1f} s; "
        f"summary: {out / 'summary.md'}"
    )
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from dmfftc.report import Row, reproduce, write_report

    def progress(row: Row) -> None:
        if row.skipped:
            print(f"  {row.scenario:8s} skipped: {row.skipped}", flush=True)
            return
        print(
            f"  {row.scenario:8s} {row.solver:8s} RMSE {row.rmse_mm:.2g} mm "
            f"(paper {row.paper_rmse_mm if row.paper_rmse_mm is not None else '–'}), "
            f"max {row.max_error_mm:.2g} mm, loop {row.loop_seconds:.2f} s",
            flush=True,
        )

    out: Path = args.out

    def write(tmp: Path) -> None:
        rows = reproduce(
            tmp, lvi_iterations=args.iterations, figures=not args.no_figures, progress=progress
        )
        write_report(rows, tmp, args.iterations, shown_as=out)
        failed = [f"{r.scenario} ({r.solver})" for r in rows if r.passed is False]
        print(
            "all scenarios meet their target"
            if not failed
            else "not meeting the target: " + ", ".join(failed)
        )

    _atomic_dir(out, write)
    print(f"report: {out / 'report.md'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmfftc`` command."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _cmd_list()
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "warmup":
            return _cmd_warmup()
        return _cmd_reproduce(args)
    except DmfftcError as exc:
        print(f"dmfftc: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `dmfftc run ... | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("dmfftc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
