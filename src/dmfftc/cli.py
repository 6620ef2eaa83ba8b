"""The ``dmfftc`` command line: ``list``, ``run``, ``reproduce``.

Errors in the input print one line (``dmfftc: error: ...``) and exit with code 2;
``run`` exits with :data:`EXIT_NOT_OK` (3) when the run's status is not ``ok`` (the path
was lost or the runtime aborted; every result is still written, and each warning is a
``warning:`` line on stderr). Outputs are written to a temporary folder and moved into
place only when complete, so a failed command leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from dmfftc.errors import ConfigError, DmfftcError
from dmfftc.outputs import check_output
from dmfftc.scenario.config import CONTROLLER_KINDS, PLANT_KINDS
from dmfftc.validation import one_line

__all__ = ["EXIT_NOT_OK", "main"]

#: Exit code of ``dmfftc run`` when the run's status is not ``ok`` (2 stays "bad input").
EXIT_NOT_OK = 3


#: Warning texts printed by this invocation (each is printed once).
_SHOWN: set[str] = set()


def _warn(text: str) -> None:
    """One ``warning: ...`` line on stderr, once per text and invocation."""
    text = one_line(text)
    if text not in _SHOWN:
        _SHOWN.add(text)
        print(f"warning: {text}", file=sys.stderr)


def _show_warning(message: Warning | str, *_: object, **__: object) -> None:
    """``warnings.showwarning`` on the command line: one line, no source line."""
    _warn(str(message))


def _report_health(result: object) -> int:
    """Print the run's warnings on stderr; the exit code for its status."""
    health = result.health  # type: ignore[attr-defined]
    for w in health.warnings:
        _warn(w)
    if health.status != "ok":
        _warn(f"status {health.status}: {health.reason}")
        return EXIT_NOT_OK
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``dmfftc: error: ...; see dmfftc run --help``."""

    def error(self, message: str) -> NoReturn:
        prog = self.prog.split()[0]
        self.exit(2, f"{prog}: error: {one_line(message)}; see {self.prog} --help\n")


def _int_at_least(lowest: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``lowest``, else a one-line error."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {lowest}, got '{text}'"
            ) from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lowest}, got {v}")
        return v

    return parse


_nonnegative_int = _int_at_least(0)
_positive_int = _int_at_least(1)


def _path(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a path, got an empty string")
    if "\0" in text:
        raise argparse.ArgumentTypeError("must be a path without NUL characters")
    return Path(text)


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
    p = _Parser(
        prog="dmfftc",
        description="Model-free fault-tolerant tracking control of redundant manipulators.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser(
        "list", help="list scenarios, controllers, solvers, estimators, plants and robots"
    )

    run = sub.add_parser("run", help="run one scenario (a name or a .toml file)")
    run.add_argument("scenario", help="scenario name (see 'dmfftc list') or path of a .toml file")
    run.add_argument(
        "--controller", choices=CONTROLLER_KINDS, help="controller (overrides the scenario's)"
    )
    run.add_argument("--solver", help="QP solver (overrides the scenario's)")
    run.add_argument("--iterations", type=_positive_int, help="lvi iterations per step")
    run.add_argument(
        "--estimator",
        help="Jacobian estimator: auto (fused with noisy sensors, else ds1), ds1, ds2, "
        "broyden, kalman, rls, fused",
    )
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
    run.add_argument("--seed", type=_nonnegative_int, help="seed of the sensor noise (>= 0)")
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
        type=_path,
        metavar="FILE",
        help="write a video of the run (.mp4 through imageio-ffmpeg, or .gif)",
    )
    run.add_argument("--out", type=_path, help="save the time series, summary and figures here")
    run.add_argument(
        "--record", type=_path, help="write the run as ROS 2 messages to this .mcap file"
    )

    cmp_ = sub.add_parser(
        "compare", help="one scenario under several controllers/estimators/solvers"
    )
    cmp_.add_argument("scenario", help="scenario name or .toml file")
    cmp_.add_argument(
        "--controllers",
        default=None,
        help="comma-separated: model-free, model-based, model-based-open, "
        "pseudoinverse, pseudoinverse-open (default: the scenario's)",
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
    cmp_.add_argument("--out", type=_path, help="save compare.csv, compare.md, errors.png here")

    sw = sub.add_parser("sweep", help="a fault campaign from a spec file (resumable)")
    sw.add_argument("spec", type=_path, help="campaign spec (.toml)")
    sw.add_argument("--out", type=_path, help="results folder (default: ./<spec name>)")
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
        type=_path,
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

    sch = sub.add_parser("schema", help="print the JSON Schema of scenario files (or sweep specs)")
    sch.add_argument(
        "kind", nargs="?", choices=("scenario", "sweep"), default="scenario", help="which file"
    )
    sch.add_argument(
        "--markdown", action="store_true", help="print the key reference (docs/scenario-keys.md)"
    )

    from dmfftc.bridge.cli import add_parsers as add_ros2_parsers

    add_ros2_parsers(sub)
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
    from dmfftc.catalog import catalog_lines

    print("\n".join(catalog_lines()))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from dmfftc.engine import run
    from dmfftc.result import _jsonable
    from dmfftc.scenario import load_scenario
    from dmfftc.simulation import build_controller
    from dmfftc.task import task_dim

    if args.out is not None:
        check_output(args.out, "--out")
    if args.video is not None:
        check_output(args.video, "--video", file=True)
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
    if args.iterations is not None and config.controller.solver != "lvi":
        raise ConfigError(
            f"--iterations applies to the lvi solver only, and the solver is "
            f"{config.controller.solver!r}: add --solver lvi"
        )
    # fail on unknown names and options before the run, not after it
    build_controller(config, config.robot.n, task_dim(config.task))
    if args.video is not None:
        _prepare_video(args.video, config.plant.kind)
    if args.record is not None:
        _check_record(args.record)
    result = run(config, args.engine)
    if args.record is not None:
        from dmfftc.recording import record_result

        record_result(result, args.record)
    if args.out is not None:

        def write(tmp: Path) -> None:
            from dmfftc.scenario.dump import write_config

            result.save(tmp)
            write_config(config, tmp)
            result.plot(tmp)  # every figure, as dmfftc.simulate(...).plot(dir) writes them

        _atomic_dir(args.out, write)
    video = None
    if args.video is not None:
        from dmfftc.animation import save_video

        video = save_video(result, args.video)  # its warnings: one line each (main)
    if args.json:
        from dmfftc.scenario.dump import scenario_to_dict

        print(json.dumps(_jsonable({**result.to_dict(), "config": scenario_to_dict(config)})))
    else:
        print(result.summary())
        if args.out is not None:
            print(f"  saved to {args.out}")
    if video is not None:
        print(f"  video: {video}", file=sys.stderr if args.json else sys.stdout)
    return _report_health(result)


def _prepare_video(path: Path, plant_kind: str) -> None:
    """Check ``--video`` before the run; for a MuJoCo run, pick the OpenGL backend while
    ``mujoco`` is not imported yet (it fixes the backend of ``mujoco.Renderer``)."""
    from dmfftc.animation import check_video_path

    check_video_path(path)
    if plant_kind == "mujoco":
        from dmfftc.render import prepare_gl

        prepare_gl()


def _check_record(path: Path) -> None:
    """``--record`` names a ``.mcap`` file in an existing folder (checked before the run)."""
    if path.suffix != ".mcap":
        raise ConfigError(f"--record must name a .mcap file, got '{one_line(str(path))}'")
    check_output(path, "--record", file=True)


def _split(text: str | None, default: str) -> list[str]:
    items = [s.strip() for s in (text or default).split(",") if s.strip()]
    return items or [default]


def _cmd_compare(args: argparse.Namespace) -> int:
    from dmfftc.compare import (
        CompareRow,
        compare,
        markdown_table,
        own_controller,
        plot_overlay,
        write_table,
    )
    from dmfftc.scenario import load_scenario

    if args.out is not None:
        check_output(args.out, "--out")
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
        controllers=_split(args.controllers, own_controller(base)),
        estimators=_split(args.estimators, base.estimator.kind),
        solvers=_split(args.solvers, default_solver),
        progress=progress,
    )
    print(markdown_table(rows))
    if args.out is not None:

        def write(tmp: Path) -> None:
            from dmfftc.scenario.dump import write_config

            write_table(rows, tmp, base.name)
            write_config(base, tmp)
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
    from dmfftc.campaign.runner import _check_executor, _check_resume

    out: Path = args.out if args.out is not None else Path(spec.name)
    check_output(out, "--out")
    _check_executor(args.scheduler, args.workers)
    planned = episodes(spec)  # validates the whole campaign before anything runs
    total = len(planned)
    _check_resume(spec, out)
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
        planned=planned,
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
            print(f"  {row.scenario:20s} skipped: {row.skipped}", flush=True)
            return
        print(
            f"  {row.scenario:20s} {row.solver:18s} RMSE {row.rmse_mm:.2g} mm "
            f"(paper {row.paper_rmse_mm if row.paper_rmse_mm is not None else '–'}), "
            f"max {row.max_error_mm:.2g} mm, loop {row.loop_seconds:.2f} s",
            flush=True,
        )

    out: Path = args.out
    check_output(out, "--out")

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


def _cmd_schema(args: argparse.Namespace) -> int:
    from dmfftc.scenario.schema import json_schema, markdown_reference

    if args.markdown:
        sys.stdout.write(markdown_reference())
    else:
        print(json.dumps(json_schema(args.kind), indent=2, ensure_ascii=False))
    return 0


def _terminated(signum: int, frame: Any) -> NoReturn:
    """SIGTERM: unwind like Ctrl-C, so temporary folders are removed."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmfftc`` command."""
    args = _parser().parse_args(argv)
    _SHOWN.clear()
    with warnings.catch_warnings():  # restored on return (main may be called in-process)
        warnings.simplefilter("always")
        warnings.showwarning = _show_warning
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    previous = None
    with contextlib.suppress(ValueError):  # not the main thread: leave the handler alone
        previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        if args.command == "list":
            return _cmd_list()
        if args.command == "schema":
            return _cmd_schema(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command in ("ros2", "ros2-sim"):
            from dmfftc.bridge import cli as ros2_cli

            return (
                ros2_cli.cmd_ros2(args) if args.command == "ros2" else ros2_cli.cmd_ros2_sim(args)
            )
        if args.command == "warmup":
            return _cmd_warmup()
        return _cmd_reproduce(args)
    except DmfftcError as exc:
        print(f"dmfftc: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `dmfftc run ... | head`
        sys.stderr.close()
        return 0
    except OSError as exc:  # an output that failed while writing (disk full, ...)
        where = f" {one_line(str(exc.filename))}" if exc.filename else ""
        print(f"dmfftc: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dmfftc: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
