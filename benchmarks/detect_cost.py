"""What ``detect = true`` costs the compiled loop, and the displacement test's share of it.

Prints, by the CPU time of this thread (compilation outside, medians of ``--rounds``):

* the fast engine's paper-B loop with the faults told to the controller, and with
  ``detect = true`` (the observer and the detector find them online);
* ``dmfftc.displacement_prune.displacement_scan_pruned`` alone, replaying that run's
  angles and commands in a compiled loop (the rings pushed as ``DisplacementTest`` pushes
  them, the windows open from sample 0, the belief 1), beside copies of it compiled from
  its source with one edit each: without the windows (what the deques cost), and the two
  exact rewrites tried in docs/performance.md (the same bits, checked here);
* with ``--counts``, what the scan does per step over the whole run (its Python source
  run with counters: slow, about 15 s).

Run from the repository root::

    python benchmarks/detect_cost.py
    python benchmarks/detect_cost.py --rounds 9 --counts

Nothing here is a test.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import inspect
import statistics
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

import dmfftc
import dmfftc.displacement as displacement
import dmfftc.displacement_prune as prune
from dmfftc.engine import simulate_fast
from dmfftc.simulation import simulate

#: Copies of the scan: name -> (text of the kernel module, its replacement).
_WINDOWS = "        for o in range(skip, nw):\n"
_TOO_LONG = "            if a < k + 2 - H or a < 0 or a < first[i]:\n                continue\n"
_SCALE = "            s = sigma * math.sqrt(2.0 / B)\n"
_TEST = "                continue\n            path ="
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "as in the package (a copy)": [],
    "without the windows (not the same outputs)": [(_WINDOWS, _WINDOWS.replace("nw", "skip"))],
    "stop at the first window too long for the region": [
        (_TOO_LONG, _TOO_LONG.replace("continue", "break"))
    ],
    "and σ √(2/B) after the displacement test": [
        (_TOO_LONG, _TOO_LONG.replace("continue", "break")),
        (_SCALE, ""),
        (_TEST, "                continue\n" + _SCALE + "            path ="),
    ],
}


def _copy(edits: list[tuple[str, str]]) -> Any:
    """``displacement_scan_pruned`` compiled from the module's source with ``edits``."""
    source = inspect.getsource(prune).replace(
        "from dmfftc.kernel_options import LEAF", "LEAF = {'_nrt': False}"
    )  # no cache: the copy has no file
    for old, new in edits:
        assert old in source, old
        source = source.replace(old, new)
    namespace: dict[str, Any] = {"__name__": "detect_cost_copy"}
    exec(compile(source, "<detect_cost copy>", "exec"), namespace)
    return namespace["displacement_scan_pruned"]


def _replay(scan: Any) -> Callable[..., int]:
    """A compiled loop that pushes the rings and calls ``scan`` at every sample."""

    @njit
    def run(theta, cmd, dt, th0, CE, CP, CQ, first, Bs, Gs, sig, sigmas, ratio, conf, belief,
            min_step, min_speed, std_target, order, after, FV, DQ, DQS, lock, rho, rho_std,
            out):  # type: ignore[no-untyped-def]  # fmt: skip
        n, H = theta.shape[1], CE.shape[0]
        p, q = np.zeros(n), np.zeros(n)
        for k in range(1, theta.shape[0]):
            j, jn = k % H, (k + 1) % H
            for i in range(n):
                c = dt * cmd[k - 1, i]
                p[i] += c
                q[i] += abs(c)
                CE[jn, i] = CE[j, i] + (theta[k, i] - th0[i] - p[i])
                CP[jn, i] = CP[j, i] + p[i]
                CQ[jn, i] = CQ[j, i] + q[i]
            scan(CE, CP, CQ, k, first, Bs, Gs, sig, sigmas, ratio, conf, belief, min_step,
                 min_speed, std_target, order, after, FV, DQ, DQS, lock, rho, rho_std)  # fmt: skip
            for i in range(n):
                out[k, 0, i] = lock[i]
                out[k, 1, i] = rho[i]
                out[k, 2, i] = rho_std[i]
        return 0

    return run


def _test_of(config: Any) -> displacement.DisplacementTest:
    """The detector's displacement test for ``config``, as ``Controller.start`` builds it."""
    detector = config.observer.build(config.robot.n, config.dt, config.sensors.joint_noise)
    for value in vars(detector).values():
        if isinstance(value, displacement.DisplacementTest):
            return value
    raise RuntimeError("this detector has no DisplacementTest")


def _timed_replay(run: Any, d: displacement.DisplacementTest, theta: Any, cmd: Any, dt: float):
    """CPU time [ms] of one replay from a fresh state, and its outputs."""
    out = np.zeros((theta.shape[0], 3, theta.shape[1]))
    args = (theta, cmd, dt, d._theta0, d._CE.copy(), d._CP.copy(), d._CQ.copy(), d._first.copy(),
            d._Bs, d._Gs, d.noise_std, d.sigmas, d.ratio, d.conf, d.belief.copy(), d.min_step,
            d.min_speed * d.dt, d.std_target, d._order, d._after, d._FV.copy(), d._DQ.copy(),
            d._DQS.copy(), d.lock.copy(), d.rho.copy(), d.rho_std.copy(), out)  # fmt: skip
    start = time.thread_time()
    run(*args)
    return 1e3 * (time.thread_time() - start), out


def _counts(config: Any) -> dict[str, float]:
    """Per step: windows looked at, skipped before the loop, and too long / too small."""
    counter: collections.Counter[str] = collections.Counter()
    source = inspect.getsource(prune.displacement_scan_pruned.py_func)
    source = source[source.index("def ") :]
    for old, key in ((_WINDOWS, "windows looked at"), (_TOO_LONG, "too long for the region"),
                     ("            if aD < min_step or aD < min_speed * (B + G):\n",
                      "below the smallest displacement")):  # fmt: skip
        head = old[: old.index("\n") + 1]  # the `for` or `if` line: count inside its body
        indent = " " * (len(head) - len(head.lstrip()) + 4)
        source = source.replace(head, head + f"{indent}COUNT[{key!r}] += 1\n", 1)
    skipped = "        COUNT['skipped before the loop'] += skip\n"
    source = source.replace(_WINDOWS, skipped + _WINDOWS, 1)
    namespace = {**vars(prune), "COUNT": counter}
    exec(compile(source, "<detect_cost counts>", "exec"), namespace)
    displacement.displacement_scan_pruned = namespace["displacement_scan_pruned"]  # Python now
    try:
        simulate(config)  # the readable loop calls it through dmfftc.displacement
    finally:
        displacement.displacement_scan_pruned = prune.displacement_scan_pruned
    return {key: value / config.steps for key, value in counter.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="timed runs of each [-]")
    parser.add_argument("--counts", action="store_true", help="also count the scan's work")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    told = dmfftc.get_scenario("paper-B")
    detected = dataclasses.replace(told, detect=True)
    loops = {}
    for name, config in (("faults told", told), ("detect = true", detected)):
        simulate_fast(config)  # compiled or loaded first
        times = []
        for _ in range(args.rounds):
            start = time.thread_time()
            result = simulate_fast(config)
            times.append(time.thread_time() - start)
        loops[name] = (1e3 * statistics.median(times), 1e3 * result.loop_seconds, result)
    print("paper-B, the fast engine (CPU time of simulate_fast; its loop_seconds):")
    for name, (cpu, loop, _) in loops.items():
        print(f"  {name:16s} {cpu:7.1f} ms   loop {loop:6.1f} ms")
    result = loops["detect = true"][2]
    test = _test_of(detected)
    test.reset(result.theta[0])
    print(f"displacement_scan_pruned replayed on that run ({detected.steps} steps, "
          f"{len(test._Bs)} windows, ring of {test._CE.shape[0]}):")  # fmt: skip
    runs = {"the package's kernel": _replay(prune.displacement_scan_pruned)}
    runs.update({name: _replay(_copy(edits)) for name, edits in VARIANTS.items()})
    reference = None
    outputs = {}
    for name, run in runs.items():
        _, outputs[name] = _timed_replay(run, test, result.theta, result.command, detected.dt)
        reference = outputs[name] if reference is None else reference
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.rounds):  # alternating, so that the load hits them alike
        for name, run in runs.items():
            times[name].append(_timed_replay(run, test, result.theta, result.command,
                                             detected.dt)[0])  # fmt: skip
    for name in runs:
        same = np.array_equal(outputs[name], reference, equal_nan=True)
        print(f"  {name:52s} {statistics.median(times[name]):6.2f} ms   same outputs: {same}")
    if args.counts:
        print("per step of the readable loop's run (all joints):")
        for key, value in _counts(detected).items():
            print(f"  {key:34s} {value:6.1f}")


if __name__ == "__main__":
    main()
