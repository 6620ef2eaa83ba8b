"""Helpers of ``benchmarks/run.py``: machine details, repeated timing, subprocesses, a table."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

__all__ = [
    "Table",
    "cold_compile_seconds",
    "dmfftc_command",
    "machine_lines",
    "median_seconds",
    "process_seconds",
]

#: A process doing what ``dmfftc run paper-B`` does, with the fast engine.
FAST_RUN = (
    "from dmfftc.scenario import load_scenario; from dmfftc.engine import simulate_fast; "
    "print(simulate_fast(load_scenario('paper-B')).summary())"
)


def _cpu_model() -> str:
    """The ``model name`` of /proc/cpuinfo (or what ``platform`` knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def machine_lines(load_only: bool = False) -> list[str]:
    """Markdown lines describing the machine (or only its load average).

    Args:
        load_only: Only the load-average line (printed again at the end).

    Returns:
        The lines.
    """
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    if load_only:
        return [f"- load average (1, 5, 15 min) at the end: {load}"]
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    versions = ", ".join(
        f"{p} {_version(p)}" for p in ("numpy", "numba", "llvmlite", "scipy", "qpsolvers", "daqp")
    )
    return [
        f"- date: {now}",
        f"- CPU: {_cpu_model()}; {os.cpu_count()} logical cores ({affinity} usable)",
        f"- OS: {platform.platform()}",
        f"- Python {platform.python_version()} ({sys.executable})",
        f"- packages: {versions}",
        f"- load average (1, 5, 15 min) at the start: {load}",
    ]


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def dmfftc_command() -> list[str]:
    """The ``dmfftc`` console script of this interpreter (``python -m dmfftc`` if none)."""
    script = Path(sys.executable).with_name("dmfftc")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dmfftc"]


def process_seconds(
    command: Sequence[str], repeats: int, env: dict[str, str] | None = None
) -> float:
    """Median wall time [s] of a whole process, after one unmeasured warm-up run.

    A warm start has Python's bytecode cache too: ``PYTHONDONTWRITEBYTECODE`` is dropped from
    the environment (set, as on some sandboxes and CI machines, every run compiles the
    package's ~90 modules from source again: about 0.2 s of a 0.9 s ``dmfftc run``).

    Args:
        command: The command line.
        repeats: Measured runs.
        env: Environment (default: this process's).

    Returns:
        The median.

    Raises:
        subprocess.CalledProcessError: If the command fails.
    """

    base = dict(os.environ if env is None else env)
    base.pop("PYTHONDONTWRITEBYTECODE", None)

    def run() -> None:
        subprocess.run(command, check=True, capture_output=True, env=base)

    run()
    return median_seconds(run, repeats)


def cold_compile_seconds(entry: str) -> float:
    """Seconds of the first call of ``dmfftc.engine.simulate_fast`` or ``dmfftc.simulate``.

    Run in a fresh process whose numba cache is an empty temporary folder, on paper-B
    shortened to 0.1 s, so that the time is the compilation of every kernel the call needs.

    Args:
        entry: ``"simulate_fast"`` or ``"simulate"``.

    Returns:
        The time [s].
    """
    module = "dmfftc.engine" if entry == "simulate_fast" else "dmfftc.simulation"
    code = (
        f"import time; from {module} import {entry}; from dmfftc.scenario import get_scenario; "
        "c = get_scenario('paper-B').with_overrides(duration=0.1); t = time.perf_counter(); "
        f"{entry}(c); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run(
            [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env
        )
    return float(out.stdout.strip().splitlines()[-1])


class Table:
    """A Markdown table of measurements, grouped in sections."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str]] = []

    def section(self, title: str) -> None:
        """Start a section (a bold row)."""
        self.rows.append((f"**{title}**", "", ""))
        print(f"... {title}", file=sys.stderr, flush=True)

    def row(self, label: str, value: str, verdict: str = "") -> None:
        """Add a measurement."""
        self.rows.append((label, value, verdict))

    @staticmethod
    def verdict(met: bool, target: str) -> str:
        """``met (target …)`` or ``MISSED (target …)``."""
        return f"{'met' if met else 'MISSED'} ({target})"

    def print(self) -> None:
        """Print the table to stdout."""
        print("| measurement | value | target |")
        print("|---|---|---|")
        for label, value, verdict in self.rows:
            print(f"| {label} | {value} | {verdict} |")


def print_measured(fill: Callable[[Table], None]) -> None:
    """Print the machine lines, the :class:`Table` that ``fill`` fills, and the load after."""
    for line in machine_lines():
        print(line)
    print()
    table = Table()
    fill(table)
    table.print()
    print()
    for line in machine_lines(load_only=True):
        print(line)


def stack_qps(
    qps: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The QPs ``(C, d, lower, upper)`` of a run stacked for a compiled loop over them.

    Returns:
        ``(Cs, ds, lower, upper, ps)``: ``Cs`` (K, P, n) and ``ds`` (K, P) zero-padded to the
        most rows ``P``, the bounds (K, n), and each QP's row count ``p`` (K,).
    """
    K, n = len(qps), qps[0][0].shape[1]
    P = max(C.shape[0] for C, _, _, _ in qps)
    Cs, ds = np.zeros((K, P, n)), np.zeros((K, P))
    los, his = np.array([q[2] for q in qps]), np.array([q[3] for q in qps])
    ps = np.array([C.shape[0] for C, _, _, _ in qps], dtype=np.int64)
    for k, (C, d, _, _) in enumerate(qps):
        Cs[k, : C.shape[0]], ds[k, : C.shape[0]] = C, d
    return Cs, ds, los, his, ps
