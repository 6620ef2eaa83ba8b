"""The ``dmfftc`` command line: ``list``, ``run``, ``reproduce``.

Errors in the input print one line (``dmfftc: error: ...``) and exit with code 2;
``run`` exits with :data:`EXIT_NOT_OK` (3) when the run's status is not ``ok`` (the path
was lost or the runtime aborted; every result is still written, and each warning is a
``warning:`` line on stderr). Outputs are written to a temporary folder and moved into
place only when complete, so a failed command leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from dmfftc.cli_parser import build_parser
from dmfftc.errors import ConfigError, DmfftcError
from dmfftc.interrupts import forget_handled_interrupt, interruptible
from dmfftc.outputs import check_output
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
    from dmfftc.result_format import json_safe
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

        print(json.dumps(json_safe({**result.to_dict(), "config": scenario_to_dict(config)})))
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
    from dmfftc.campaign.resume import check_spec
    from dmfftc.campaign.runner import check_executor, read_rows

    out: Path = args.out if args.out is not None else Path(spec.name)
    check_output(out, "--out")
    check_executor(args.scheduler, args.workers)
    planned = episodes(spec)  # validates the whole campaign before anything runs
    total = len(planned)
    done = read_rows(out / "episodes.csv")
    check_spec(spec, out, done)  # the rows are checked again, and probed, by run_campaign
    resumed = f" ({len(done)} done)" if done else ""
    print(f"{spec.name}: {total} episodes -> {out / 'episodes.csv'}{resumed}", file=sys.stderr)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmfftc`` command."""
    args = build_parser().parse_args(argv)
    _SHOWN.clear()
    with warnings.catch_warnings():  # restored on return (main may be called in-process)
        warnings.simplefilter("always")
        warnings.showwarning = _show_warning
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    with interruptible():  # SIGTERM unwinds like Ctrl-C, so temporary folders are removed
        return _dispatch_command(args)


def _dispatch_command(args: argparse.Namespace) -> int:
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
        forget_handled_interrupt()  # or python -m exits by SIGINT after returning 130
        print("dmfftc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # python -m dmfftc.cli: the command, as python -m dmfftc runs it
    from dmfftc.console import main as console_main

    sys.exit(console_main())
