"""Compile time reported apart from the loop time, the first-use notice and ``dmfftc warmup``."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dmfftc.engine import run
from dmfftc.scenario import get_scenario
from dmfftc.warmup import NOTICE, NOTICE_AFTER_S, compiling, warm_readable

SRC = str(Path(__file__).resolve().parents[1] / "src")


def test_a_cold_cache_run_reports_its_compile_time_apart(tmp_path: Path):
    """A fresh NUMBA_CACHE_DIR: the compilation goes into compile_seconds, not loop_seconds.

    The readable loop with the pseudoinverse controller compiles the fewest kernels of a
    real run (about 4 s; with a QP solver about 1.5 min on a busy 2-core machine, which the
    rest of the suite compiles and keeps); every run times it with the same
    ``warmup.compiling`` block.
    """
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": SRC}
    cmd = [sys.executable, "-m", "dmfftc.cli", "run", "paper-B", "--duration", "0.1", "--json",
           "--engine", "readable", "--controller", "pseudoinverse"]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    summary = json.loads(out.stdout)  # stdout is the JSON alone: the notice goes to stderr
    assert any((tmp_path / "numba").rglob("*.nbi")), "the run did not use the fresh cache"
    # Compiling the kernels takes seconds; 100 control steps of the readable loop take about
    # 10 ms: a factor of 10 between them holds on any machine.
    assert summary["compile_seconds"] > 10 * summary["loop_seconds"] > 0.0
    if summary["compile_seconds"] > NOTICE_AFTER_S + 1.0:
        assert NOTICE in out.stderr
        assert "dmfftc: compiled in" in out.stderr


def test_compiling_announces_a_long_block_once():
    stream = io.StringIO()
    with compiling(stream, after=0.0) as watch:
        deadline = time.monotonic() + 10.0
        while not watch.announced and time.monotonic() < deadline:
            time.sleep(0.01)
    assert watch.announced
    lines = stream.getvalue().splitlines()
    assert lines[0] == NOTICE
    assert lines[1].startswith("dmfftc: compiled in ")
    assert len(lines) == 2
    assert watch.seconds > 0.0


def test_compiling_is_silent_for_a_short_block():
    stream = io.StringIO()
    with compiling(stream, after=60.0) as watch:
        pass
    assert stream.getvalue() == ""
    assert not watch.announced
    assert 0.0 <= watch.seconds < 60.0


@pytest.mark.parametrize("engine", ["fast", "readable"])
def test_run_reports_compile_seconds_in_the_json(engine: str):
    config = get_scenario("paper-B").with_overrides(duration=0.05)
    result = run(config, engine)
    d = result.to_dict()
    assert d["compile_seconds"] == result.compile_seconds >= 0.0
    assert d["loop_seconds"] == result.loop_seconds > 0.0
    if engine == "readable":
        assert warm_readable(config) == 0.0  # warmed once per kind of scenario and process


#: The subprocesses' preamble: ``compiled_by(call)``, the kernel signatures a call adds.
_OVERLOADS = """
import dataclasses, json, sys
from numba.core.registry import CPUDispatcher
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate
from dmfftc.warmup import warm_readable

def overloads():
    return {f"{name}.{k}": len(v.overloads) for name, mod in list(sys.modules.items())
            if name.startswith("dmfftc") for k, v in vars(mod).items()
            if isinstance(v, CPUDispatcher)}

def compiled_by(call):
    before = overloads()
    call()
    after = overloads()
    return {k: [before.get(k, 0), v] for k, v in after.items() if v != before.get(k, 0)}
"""

_LOOP_COMPILES = (
    _OVERLOADS
    + """

base = get_scenario("paper-E").with_overrides(solver="exact")
faults = tuple(dataclasses.replace(f, start=0.1 * f.start, end=0.1 * f.end) for f in base.faults)
config = dataclasses.replace(base, faults=faults, duration=2.5)  # locks at 1 s and 2 s
warm_readable(config)
print(json.dumps(compiled_by(lambda: simulate(config))))
"""
)


def test_the_warm_up_leaves_no_kernel_to_compile_in_the_timed_loop():
    """A fault that starts mid-run (paper-E's locks, here at 1 s and 2 s) takes the
    controller's Python step; warm_readable runs its faults from the first step, so the
    timed readable loop loads or compiles no kernel signature of its own (a fresh process)."""
    p = subprocess.run(
        [sys.executable, "-c", _LOOP_COMPILES], capture_output=True, text=True, timeout=600
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout.strip().splitlines()[-1]) == {}


_SECOND_KIND = (
    _OVERLOADS
    + """

first = get_scenario("paper-B").with_overrides(duration=0.05, estimator="kalman")
warm_readable(first)
simulate(first)
second = first.with_overrides(objective=sys.argv[1])  # the same kind but for its objective
warm_readable(second)
print(json.dumps(compiled_by(lambda: simulate(second))))
"""
)


def test_a_run_with_another_objective_is_warmed_apart():
    """The objectives compute their (p, S) in kernels of their own: warm_readable tells a run
    by its objective too, so a second run in the same process that differs only by its
    objective compiles nothing in its timed loop."""
    p = subprocess.run(
        [sys.executable, "-c", _SECOND_KIND, "smooth"], capture_output=True, text=True, timeout=600
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout.strip().splitlines()[-1]) == {}


_BINDINGS = """
import sys, warnings
from dataclasses import replace
from dmfftc import numba_startup
numba_startup.install()  # the dmfftc command's start-up: scipy.linalg not imported by numba
from dmfftc import get_scenario
from dmfftc.engine import prepare
from dmfftc.warmup import compiling
warnings.simplefilter("ignore")
name = sys.argv[1]
cfg = get_scenario(name).with_overrides(duration=0.05)
if name == "paper-D":
    cfg = replace(cfg, controller=replace(cfg.controller, kind="pseudoinverse"))
else:
    cfg = replace(cfg, sensors=replace(cfg.sensors, position_noise=1e-4))
with compiling():
    prep = prepare(cfg)
    before = "scipy.linalg.cython_lapack" in sys.modules
    prep.load_kernel()
blas, lapack = "scipy.linalg.cython_blas", "scipy.linalg.cython_lapack"
print(before, blas in sys.modules, lapack in sys.modules)
"""


@pytest.mark.parametrize("name", ["paper-B", "paper-D"])  # the fused filter; the pseudoinverse
def test_blas_bindings_are_imported_before_the_timed_loop(name: str) -> None:
    """numba's BLAS/LAPACK import scipy.linalg's Cython bindings at their first call; under
    the ``dmfftc`` command's lean start-up nothing has imported them before, so
    ``load_kernel`` does (0.15 s that ``dmfftc run paper-B --position-noise 1e-4`` counted
    in ``loop_seconds`` before: 0.21–0.23 against 0.07–0.08 s after)."""
    p = subprocess.run(
        [sys.executable, "-c", _BINDINGS, name], capture_output=True, text=True, timeout=600
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["False", "True", "True"]
