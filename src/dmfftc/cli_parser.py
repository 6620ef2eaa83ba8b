"""The ``dmfftc`` command's arguments: the parser, its one-line errors and its value checks.

A bad flag value is refused by argparse before any work starts, with one line naming the
flag and what is allowed (exit code 2); :mod:`dmfftc.cli` runs the commands.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from dmfftc.scenario.config import CONTROLLER_KINDS, PLANT_KINDS
from dmfftc.validation import one_line

__all__ = ["build_parser"]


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


def build_parser() -> argparse.ArgumentParser:
    """The ``dmfftc`` command's argument parser (every subcommand, its flags and their checks)."""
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
