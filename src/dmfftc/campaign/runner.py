"""Run a campaign: episodes in parallel, one CSV row each, resumable.

Rows are appended to ``episodes.csv`` as episodes finish (one ``write`` and
``flush`` per chunk of episodes), so an interrupted campaign loses only the
chunks in flight; a re-run reads the file, drops a torn last line, and skips
the episodes whose key is already there, once it has checked that the spec is the
same and that this dmfftc reproduces a stored row (:mod:`dmfftc.campaign.resume`).
Metrics do not depend on the executor: every episode is deterministic given its
inputs and seed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from dmfftc.campaign.progress import Progress
from dmfftc.campaign.resume import SPEC_FILE, check_reproduced, check_spec
from dmfftc.campaign.spec import Episode, SweepSpec, episodes
from dmfftc.errors import BackendNotInstalledError, ConfigError, DmfftcError, EstimatorDivergedError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["FIELDS", "check_executor", "read_rows", "run_campaign", "run_episode"]

FIELDS = (
    "key",
    "robot",
    "trajectory",
    "faults",
    "pose",
    "theta0",
    "noise",
    "controller",
    "solver",
    "estimator",
    "seed",
    "rmse_mm",
    "max_error_mm",
    "detection_latency_s",
    "success",
    "status",
    "error",
    "seconds",
    # issue 14 (coverage): filled when the spec asks for them, else empty
    "objective",
    "reference_rmse_mm",
    "reference_ok",
    "feasible",
    "oracle_rmse_mm",
    "oracle_note",
)


def run_episode(
    ep: Episode,
    spec: SweepSpec,
    base: ScenarioConfig | None = None,
    outcome: Result | Exception | None = None,
) -> dict[str, Any]:
    """Run one episode and return its row (errors become a failed row, not an exception).

    ``base`` is ``spec.base_config()``, passed in to build it once per chunk. ``outcome`` is
    the episode's result (or the exception its run raised) when it was run already, by the
    parallel executor; the row is then built from it, as from a run here (an estimate that
    blew up is run again by :func:`dmfftc.engine.run`, which reports it ``aborted``).
    """
    from dmfftc.engine import run

    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "key": ep.key,
        "robot": ep.robot,
        "trajectory": ep.trajectory,
        "faults": "+".join(str(j) for j in ep.faults) or "none",
        "pose": ep.pose,
        "theta0": " ".join(f"{v:.6f}" for v in ep.theta0),
        "noise": ep.noise,
        "controller": ep.controller,
        "solver": ep.solver,
        "estimator": ep.estimator,
        "seed": ep.seed,
        "rmse_mm": math.nan,
        "max_error_mm": math.nan,
        "detection_latency_s": "",
        "success": False,
        "status": "aborted",
        "error": "",
        "objective": ep.objective,
    }
    res = None
    try:
        if isinstance(outcome, EstimatorDivergedError):
            outcome = None  # run() falls back to the readable loop, as on one process
        if isinstance(outcome, Exception):
            raise outcome
        if outcome is None:
            res = run(ep.config(spec.base_config() if base is None else base, spec))
        else:
            res = outcome
        found = [
            e.latency_s
            for e in res.detections
            if e.kind == "locked" and e.joint in ep.faults and e.latency_s is not None
        ]
        if found:
            row["detection_latency_s"] = max(found)  # the last of the locked joints found
        row["rmse_mm"] = res.rmse_mm
        row["max_error_mm"] = res.max_error_mm
        row["success"] = bool(math.isfinite(res.rmse_mm) and res.rmse_mm <= spec.success_rmse_mm)
        row["status"] = res.status
    except DmfftcError as exc:
        row["error"] = str(exc).replace("\n", " ")
    if spec.reference or spec.oracle:
        from dmfftc.campaign.coverage import coverage_columns

        row.update(coverage_columns(ep, spec, base, res))
    ran = outcome.loop_seconds if isinstance(outcome, Result) else 0.0  # in the parallel call
    row["seconds"] = time.perf_counter() - t0 + ran
    return row


def _run_chunk(chunk: Sequence[Episode], spec: SweepSpec) -> list[dict[str, Any]]:
    base = spec.base_config()
    return [run_episode(ep, spec, base) for ep in chunk]


def _threaded(todo: Sequence[Episode], spec: SweepSpec) -> bool:
    """Whether the fast engine runs every episode of ``todo`` (then threads serve them all)."""
    from dmfftc.engine import supports

    if spec.reference or spec.oracle:
        # the coverage columns run in Python after each episode (the readable true-model
        # run, the optimiser): a process pool runs them in parallel, threads would not
        return False
    base = spec.base_config()
    try:
        return all(supports(ep.config(base, spec)) for ep in todo)
    except DmfftcError:
        return False


def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of an ``episodes.csv`` (a torn last line is dropped)."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # the last row was cut by an interruption
    rows = list(csv.DictReader(io.StringIO(text)))
    # files written before a column was added still resume (the new columns are empty)
    blank = dict.fromkeys(FIELDS, "")
    return [
        {**blank, **r}
        for r in rows
        if None not in r and None not in r.values() and set(r) <= set(FIELDS)
    ]


def _rewrite(path: Path, rows: list[dict[str, str]]) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _chunks(items: Sequence[Episode], size: int) -> Iterator[list[Episode]]:
    for i in range(0, len(items), size):
        yield list(items[i : i + size])


def _die_with_parent(parent: int) -> None:
    """Pool-worker initializer: exit when the main process dies (even by SIGKILL).

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; everywhere: a thread that watches
    the parent's pid.
    """
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # already orphaned
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def check_executor(scheduler: str | None, dask_workers: int | None) -> None:
    """Fail on a missing Dask before anything is written."""
    if scheduler is not None or dask_workers is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise BackendNotInstalledError(
                "the Dask executor needs dask.distributed: pip install 'dmfftc[dask]' "
                "(or run without --workers/--scheduler)"
            ) from None


def _executor_map(
    chunks: list[list[Episode]],
    spec: SweepSpec,
    workers: int | None,
    scheduler: str | None,
    dask_workers: int | None,
    threads: bool = False,
) -> Iterable[list[dict[str, Any]]]:
    if scheduler is not None or dask_workers is not None:
        try:
            from distributed import Client, LocalCluster
            from distributed import as_completed as dask_completed
        except ImportError:
            raise BackendNotInstalledError(
                "the Dask executor needs dask.distributed: pip install 'dmfftc[dask]'"
            ) from None
        cluster = None
        if scheduler is not None:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=dask_workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = Client(cluster)
        try:
            futures = [client.submit(_run_chunk, c, spec, pure=False) for c in chunks]
            for fut in dask_completed(futures):
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if threads:  # one process, the episodes on n threads (dmfftc.campaign.threaded)
        from dmfftc.campaign.threaded import threaded_rows

        yield from threaded_rows(chunks, spec, n)
        return
    if n <= 1:
        for c in chunks:
            yield _run_chunk(c, spec)
        return
    pool = ProcessPoolExecutor(max_workers=n, initializer=_die_with_parent, initargs=(os.getpid(),))
    try:
        futs = [pool.submit(_run_chunk, c, spec) for c in chunks]
        for f in as_completed(futs):
            yield f.result()
    finally:  # interrupted (Ctrl-C, SIGTERM): wait for the running chunks, not the queued ones
        pool.shutdown(wait=True, cancel_futures=True)


def run_campaign(
    spec: SweepSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_workers: int | None = None,
    chunk_size: int = 10,
    progress: bool = True,
    limit: int | None = None,
    threads: bool | None = None,
    planned: list[Episode] | None = None,
) -> list[dict[str, str]]:
    """Run (or resume) ``spec`` into ``out/episodes.csv``; return all rows.

    Args:
        spec: the campaign.
        out: its folder (created).
        workers: local processes (default: one per core; 1 runs in this process).
        scheduler: address of a running Dask scheduler to submit to.
        dask_workers: start a local Dask cluster with this many workers.
        chunk_size: episodes per task.
        progress: draw a progress bar on stderr.
        limit: run at most this many new episodes (for tests and trials).
        threads: run the local episodes in this process, each chunk in one compiled call
            whose episodes share ``workers`` numba threads (:func:`dmfftc.batch.simulate_many`)
            instead of in worker processes. ``None`` (default): when the executor is local and
            the fast engine runs every episode. The rows are the same either way.
        planned: ``episodes(spec)`` if the caller has it already (it is not rebuilt).
    """
    check_executor(scheduler, dask_workers)
    # every name and setting checked before anything is written
    todo_all = episodes(spec) if planned is None else planned
    path = out / "episodes.csv"
    done = read_rows(path)
    record = check_spec(spec, out, done)
    seen = {r["key"] for r in done}
    todo = [ep for ep in todo_all if ep.key not in seen]
    if limit is not None:
        todo = todo[:limit]
    if todo:  # rows will be appended: to rows this code computes alike (before any write)
        check_reproduced(spec, out, done, todo_all, _run_chunk, FIELDS)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{SPEC_FILE}.tmp"
    tmp.write_text(json.dumps(record, indent=1, sort_keys=True))
    os.replace(tmp, out / SPEC_FILE)
    from dmfftc.scenario.dump import write_config

    write_config(spec.base_config(), out)
    _rewrite(path, done)  # drop a torn line and normalise before appending
    bar = Progress(len(seen) + len(todo), len(seen), sys.stderr) if progress else None
    local = scheduler is None and dask_workers is None
    if threads is None:
        threads = local and (workers is None or workers > 1) and _threaded(todo, spec)
    elif threads and not local:
        raise ConfigError("threads = True runs the episodes locally; drop the Dask scheduler")
    with path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        try:
            for rows in _executor_map(
                list(_chunks(todo, chunk_size)), spec, workers, scheduler, dask_workers, threads
            ):
                buf = io.StringIO()
                csv.DictWriter(buf, fieldnames=FIELDS).writerows(rows)
                fh.write(buf.getvalue())  # one write per chunk
                fh.flush()
                if bar is not None:
                    bar.update(len(rows))
        finally:
            if bar is not None:
                bar.close()
        del writer
    return read_rows(path)
