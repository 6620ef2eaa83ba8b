"""Start-up time: the whole ``dmfftc run paper-B`` process and ``import dmfftc``, warm.

Beside them, in the same rounds, the baseline ``python -c "import numpy"`` (the least any
process of this package pays) and ``dmfftc run paper-B`` with numba's own start-up
(``DMFFTC_NUMBA_FULL_STARTUP=1``, see ``dmfftc.numba_startup``). "Warm" means what a user
has after an install and a first run: numba's cache filled (one unmeasured run, which
compiles if the cache is cold) and the package's bytecode compiled (``compileall`` on the
package folder, as ``pip install`` does; ``PYTHONDONTWRITEBYTECODE`` would otherwise make
every process compile ~70 modules from source).

Run from the repository root::

    python benchmarks/startup.py            # 9 rounds
    python benchmarks/startup.py --runs 21  # more rounds on a loaded machine
    python benchmarks/startup.py --stages   # also where the time of one run goes
    python benchmarks/startup.py --baseline-src /tmp/old/src  # beside another checkout's src

Every figure is a median over the rounds, the commands interleaved so that a change of the
machine's load hits them alike; the CPU time (user + system of the child) is printed beside
the wall time, being less sensitive to other processes. Nothing here is a test.
"""

from __future__ import annotations

import argparse
import compileall
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: Target of issue 13: the whole ``dmfftc run paper-B`` process, warm [s].
TARGET_RUN_S = 0.6

#: In-process stages of one ``dmfftc run paper-B``, as ``dmfftc.console.main`` runs it where
#: the package has that module (``--stages``): CPU and wall time of each, then the total CPU
#: time at the end (the parent subtracts it from the child's to get the interpreter's exit).
STAGES = r"""
import gc, os, sys, time
marks = []
def mark(name): marks.append((name, time.process_time(), time.perf_counter()))
mark("interpreter start-up")
# the package has dmfftc.console (looked up without importing the package)
lean = any(os.path.isfile(os.path.join(p, "dmfftc", "console.py")) for p in sys.path if p)
gc.disable() if lean else None  # what dmfftc.console.main does around its imports
if lean:  # what dmfftc.console.main does first (only where the package has it)
    from dmfftc import numba_startup
    numba_startup.install()
import numpy; mark("import numpy")
import numba; mark("import numba")
import pydantic; mark("import pydantic")
import dmfftc.cli as cli; mark("import dmfftc.cli (the package, pydantic schemas)")
gc.freeze() if lean else None
gc.enable()
from dmfftc.engine import run
from dmfftc.scenario import load_scenario
from dmfftc.simulation import build_controller
from dmfftc.task import task_dim
mark("import the run's modules")
args = cli.build_parser().parse_args(["run", "paper-B"])
config = load_scenario("paper-B")
build_controller(config, config.robot.n, task_dim(config.task)); mark("parse, scenario, checks")
result = run(config)
loop = result.loop_seconds
mark("engine.run: kernels loaded, babbling, loop")
text = result.summary(); code = cli._report_health(result); mark("summary")
gc.freeze() if lean else None
prev_c, prev_w = 0.0, marks[0][2]
for name, c, w in marks:
    print(f"{name}\t{c - prev_c}\t{w - prev_w}"); prev_c, prev_w = c, w
print(f"  of which the control loop (loop_seconds, wall)\t{loop}\t{loop}")
print(f"cpu\t{time.process_time()}")
"""


def _timed(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall time [s] and child CPU time [s] (user + system) of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def _warm(env: dict[str, str]) -> str:
    """Fill numba's cache and the package's bytecode cache; say what was done."""
    import dmfftc

    folder = Path(dmfftc.__file__).parent
    compiled = compileall.compile_dir(str(folder), quiet=1)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dmfftc", "run", "paper-B"], check=True,
                   capture_output=True, env=env)  # fmt: skip
    first = time.perf_counter() - start
    return (f"bytecode of {folder} compiled ({'ok' if compiled else 'not writable'}); "
            f"first run (numba cache filled if cold) {first:.1f} s")  # fmt: skip


def _stages(commands: dict[str, dict[str, str]], rounds: int) -> None:
    """Medians of each in-process stage of ``dmfftc run paper-B`` for each environment."""
    for label, env in commands.items():
        cpu: dict[str, list[float]] = {}
        wall: dict[str, list[float]] = {}
        for _ in range(rounds):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            out = subprocess.run([sys.executable, "-c", STAGES], check=True,
                                 capture_output=True, text=True, env=env).stdout  # fmt: skip
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            child = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
            for line in out.splitlines():
                name, *values = line.split("\t")
                if name == "cpu":
                    cpu.setdefault("interpreter exit", []).append(child - float(values[0]))
                    wall.setdefault("interpreter exit", []).append(float("nan"))
                    continue
                cpu.setdefault(name, []).append(float(values[0]))
                wall.setdefault(name, []).append(float(values[1]))
        print(f"\nwhere the time of one run goes, {label} (medians of {rounds}):")
        print(f"  {'stage':55s} {'cpu':>9s} {'wall':>9s}")
        for name in cpu:
            c, w = statistics.median(cpu[name]), statistics.median(wall[name])
            shown = "" if w != w else f"{1e3 * w:7.1f}ms"
            print(f"  {name:55s} {1e3 * c:7.1f}ms {shown:>9s}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9, help="rounds (default 9)")
    parser.add_argument("--stages", action="store_true", help="also time the run's stages")
    parser.add_argument(
        "--baseline-src", type=Path, metavar="DIR", help="also time the package in DIR"
    )
    args = parser.parse_args()
    env = dict(os.environ)
    env.pop("DMFFTC_NUMBA_FULL_STARTUP", None)
    full = {**env, "DMFFTC_NUMBA_FULL_STARTUP": "1"}
    py = sys.executable
    commands = {
        'python -c "import numpy" (baseline)': ([py, "-c", "import numpy"], env),
        'python -c "import dmfftc"': ([py, "-c", "import dmfftc"], env),
        "dmfftc run paper-B": ([py, "-m", "dmfftc", "run", "paper-B"], env),
        "dmfftc run paper-B, numba's own start-up": (
            [py, "-m", "dmfftc", "run", "paper-B"], full),
    }  # fmt: skip
    if args.baseline_src is not None:
        old = {**env, "PYTHONPATH": str(args.baseline_src.resolve())}
        commands[f"dmfftc run paper-B from {args.baseline_src}"] = (
            [py, "-m", "dmfftc", "run", "paper-B"], old)  # fmt: skip
        commands[f'python -c "import dmfftc" from {args.baseline_src}'] = (
            [py, "-c", "import dmfftc"], old)  # fmt: skip
    load = os.getloadavg()
    print(f"load average at the start: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} "
          f"({os.cpu_count()} cores)")  # fmt: skip
    print(_warm(env))
    if args.baseline_src is not None:
        compileall.compile_dir(str(args.baseline_src), quiet=1)
        subprocess.run(commands[f"dmfftc run paper-B from {args.baseline_src}"][0], check=True,
                       capture_output=True, env=commands[f"dmfftc run paper-B from "
                                                         f"{args.baseline_src}"][1])  # fmt: skip
    wall: dict[str, list[float]] = {k: [] for k in commands}
    cpu: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(args.runs):
        for name, (command, environ) in commands.items():
            w, c = _timed(command, environ)
            wall[name].append(w)
            cpu[name].append(c)
    base_w = statistics.median(wall['python -c "import numpy" (baseline)'])
    base_c = statistics.median(cpu['python -c "import numpy" (baseline)'])
    print(f"\nmedians of {args.runs} interleaved rounds:")
    print(f"  {'command':45s} {'wall':>8s} {'÷ numpy':>8s} {'cpu':>8s} {'÷ numpy':>8s}")
    for name in commands:
        w, c = statistics.median(wall[name]), statistics.median(cpu[name])
        print(f"  {name:45s} {w:7.3f}s {w / base_w:7.2f}× {c:7.3f}s {c / base_c:7.2f}×")
    run_w = statistics.median(wall["dmfftc run paper-B"])
    full_w = statistics.median(wall["dmfftc run paper-B, numba's own start-up"])
    print(f"\nlean numba start-up / numba's own: {run_w / full_w:.2f}× (wall)")
    verdict = "met" if run_w <= TARGET_RUN_S else "missed (on this machine and load)"
    print(f"target: dmfftc run paper-B <= {TARGET_RUN_S} s warm: {run_w:.3f} s, {verdict}")
    if args.stages:
        stage_envs = {"this package": env}
        if args.baseline_src is not None:
            stage_envs[str(args.baseline_src)] = commands[
                f"dmfftc run paper-B from {args.baseline_src}"][1]  # fmt: skip
        _stages(stage_envs, args.runs)
    load = os.getloadavg()
    print(f"\nload average at the end: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f}")


if __name__ == "__main__":
    main()
