"""Where a cold compile spends its time: numba's compile time per kernel, callees subtracted.

Runs paper-B for 0.01 s (the fast engine, or the readable loop) with an empty numba cache
of its own (a temporary ``NUMBA_CACHE_DIR``, set before numba is imported), times every
``Dispatcher.compile`` call and prints the kernels by their own time: the call's time less
that of the kernels compiled inside it (numba compiles a callee while it compiles its
caller). Run from the repository root (minutes: it compiles from nothing)::

    python benchmarks/compile_profile.py                # the fast engine
    python benchmarks/compile_profile.py --readable     # the readable loop
    python benchmarks/compile_profile.py --top 40

Nothing here is a test; the times are wall times of this process.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from typing import Any


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readable", action="store_true", help="the readable loop")
    parser.add_argument("--top", type=int, default=20, help="kernels to print (default: 20)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["NUMBA_CACHE_DIR"] = cache  # before numba reads its configuration
        if "numba" in sys.modules:
            raise SystemExit("compile_profile.py: numba was imported before the cache was set")
        rows, total = profile(args.readable)
    own: dict[str, list[float]] = {}
    for name, inclusive, exclusive in rows:
        entry = own.setdefault(name, [0.0, 0.0])
        entry[0] = max(entry[0], inclusive)
        entry[1] += exclusive
    loop = "readable loop" if args.readable else "fast engine"
    print(f"paper-B, {loop}, an empty cache: {total:.1f} s, {len(rows)} compile calls")
    print("| kernel | own time [s] | with its callees [s] |")
    print("|---|---|---|")
    for name, (inclusive, exclusive) in sorted(own.items(), key=lambda kv: -kv[1][1])[: args.top]:
        print(f"| `{name}` | {exclusive:.1f} | {inclusive:.1f} |")
    return 0


def profile(readable: bool) -> tuple[list[tuple[str, float, float]], float]:
    """``[(kernel, seconds with callees, own seconds)]`` of every compile call, and the run's
    wall time [s]."""
    from numba.core import dispatcher

    from dmfftc.engine import simulate_fast
    from dmfftc.scenario import get_scenario
    from dmfftc.simulation import simulate

    original = dispatcher.Dispatcher.compile
    stack: list[list[float]] = []
    rows: list[tuple[str, float, float]] = []

    def timed(self: Any, sig: Any) -> Any:
        stack.append([0.0])  # the time of the callees compiled inside this call
        start = time.perf_counter()
        try:
            return original(self, sig)
        finally:
            seconds = time.perf_counter() - start
            inner = stack.pop()[0]
            if stack:
                stack[-1][0] += seconds
            name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
            rows.append((name, seconds, seconds - inner))

    dispatcher.Dispatcher.compile = timed  # type: ignore[method-assign]
    try:
        config = get_scenario("paper-B").with_overrides(duration=0.01)
        start = time.perf_counter()
        (simulate if readable else simulate_fast)(config)
        return rows, time.perf_counter() - start
    finally:
        dispatcher.Dispatcher.compile = original  # type: ignore[method-assign]


if __name__ == "__main__":
    raise SystemExit(main())
