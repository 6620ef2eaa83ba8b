"""Where a scenario's compiled loop spends its time, per numba function (Linux ``perf``).

``perf`` samples the machine code numba loaded, but names none of it (numba emits no perf
map). This script runs the scenario again and again in a child process under ``perf record``;
the child then writes the address, size and name of every function of the libraries numba
loaded (read from their ELF symbol tables, addresses from numba's JIT engine), and the
parent maps the samples onto them. numba's mangled names are shown as dotted paths
(``dmfftc.displacement_prune.displacement_scan_pruned``); samples outside compiled code are
shown by library and symbol (the interpreter, libm, the kernel). Shares are of all samples
of the child, its set-up included: compare functions with each other, and with a second
run of the same command. Inlined kernels are counted in their caller. Nothing here is a test.

Run from the repository root (``perf`` must be allowed to sample the process: root, or
``kernel.perf_event_paranoid`` ≤ 1)::

    python benchmarks/jit_profile.py                      # paper-B, 6 s of runs
    python benchmarks/jit_profile.py paper-B --detect     # the same with detect = true
    python benchmarks/jit_profile.py paper-C --seconds 10 --top 40
    python benchmarks/jit_profile.py paper-B --noise 1e-4 --estimator auto --detect
    python benchmarks/jit_profile.py paper-B --joint-noise 1e-4 --estimator auto --detect
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = "DMFFTC_JIT_PROFILE_SYMBOLS"


def dotted(mangled: str) -> str:
    """numba's ``_ZN<len><name>...`` as ``a.b.c`` (the rest of the mangled name dropped)."""
    if not mangled.startswith("_ZN"):
        return mangled
    rest, parts = mangled[3:], []
    while rest[:1].isdigit():
        digits = re.match(r"\d+", rest)
        assert digits is not None
        length = int(digits.group())
        rest = rest[len(digits.group()) :]
        parts.append(rest[:length])
        rest = rest[length:]
    return ".".join(parts) or mangled[:60]


def child(args: argparse.Namespace, out: str) -> None:
    """Run the scenario of ``args`` for ``args.seconds``, then write the functions to ``out``."""
    import dataclasses
    import time
    import warnings

    import numba.core.codegen as codegen

    import dmfftc
    from dmfftc.engine import simulate_fast
    from dmfftc.numba_bitcode import ELF_FUNCTION, elf_symbols

    kept: list[object] = []
    original = codegen.CPUCodeLibrary._set_compiled_object

    def keep(self: object, value: bytes) -> None:  # the object code numba drops after loading
        self._profile_object = value  # type: ignore[attr-defined]
        kept.append(self)
        original(self, value)

    codegen.CPUCodeLibrary._set_compiled_object = keep  # type: ignore[method-assign]
    warnings.simplefilter("ignore")
    config = dmfftc.get_scenario(args.scenario)
    if args.noise or args.joint_noise:
        sensors = dataclasses.replace(
            config.sensors, position_noise=args.noise, joint_noise=args.joint_noise
        )
        config = dataclasses.replace(config, sensors=sensors)
    if args.detect:
        config = dataclasses.replace(config, detect=True)
    if args.estimator:
        config = config.with_overrides(estimator=args.estimator)
    simulate_fast(config)  # compiles, or loads from numba's cache; refuses what it cannot run
    start = time.perf_counter()
    runs = 0
    while time.perf_counter() - start < args.seconds:
        simulate_fast(config)
        runs += 1
    with open(out, "w") as fh:
        fh.write(f"# runs {runs}\n")
        for library in kept:
            engine = library._codegen._engine  # type: ignore[attr-defined]
            symbols = elf_symbols(library._profile_object) or []  # type: ignore[attr-defined]
            for name, _, size in (e for e in symbols if e[1] == ELF_FUNCTION):
                address = engine.get_function_address(name)
                if address:
                    fh.write(f"{address:x} {size} {name}\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenario", nargs="?", default="paper-B")
    parser.add_argument("--detect", action="store_true", help="run it with detect = true")
    parser.add_argument("--noise", type=float, default=0.0, help="end-effector noise σr [m]")
    parser.add_argument("--joint-noise", type=float, default=0.0, help="encoder noise σθ [rad]")
    parser.add_argument("--estimator", help="the estimator by name (auto: fused on noise)")
    parser.add_argument("--seconds", type=float, default=6.0, help="how long to loop [s]")
    parser.add_argument("--top", type=int, default=25, help="rows to print")
    parser.add_argument("--frequency", type=int, default=4000, help="samples per second")
    args = parser.parse_args()
    if os.environ.get(_CHILD):
        child(args, os.environ[_CHILD])
        return
    if shutil.which("perf") is None:
        sys.exit("jit_profile: needs Linux perf (apt install linux-tools-generic or similar)")
    with tempfile.TemporaryDirectory() as tmp:
        data, symbols = Path(tmp) / "perf.data", Path(tmp) / "symbols.txt"
        cmd = ["perf", "record", "-q", "-F", str(args.frequency), "-o", str(data), "--",
               sys.executable, __file__, *sys.argv[1:]]  # fmt: skip
        subprocess.run(cmd, check=True, env={**os.environ, _CHILD: str(symbols)})
        table = [line.split(" ", 2) for line in symbols.read_text().splitlines()]
        runs = table.pop(0)[2]
        funcs = sorted((int(a, 16), int(s), dotted(n.strip())) for a, s, n in table)
        starts = [f[0] for f in funcs]
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip,sym,dso"],
                                capture_output=True, text=True, check=True).stdout  # fmt: skip
    shares: collections.Counter[str] = collections.Counter()
    total = 0
    for line in script.splitlines():
        fields = line.split()
        if not fields:
            continue
        total += 1
        try:
            ip = int(fields[0], 16)
        except ValueError:
            continue
        i = bisect.bisect_right(starts, ip) - 1
        if i >= 0 and ip < funcs[i][0] + max(funcs[i][1], 1):
            shares["[numba] " + funcs[i][2]] += 1
        else:
            shares[" ".join(fields[1:])[:80]] += 1
    what = args.scenario + "".join(
        f" {label}" for label, on in (("detect", args.detect), (f"σr={args.noise:g}", args.noise),
                                      (f"σθ={args.joint_noise:g}", args.joint_noise),
                                      (f"estimator={args.estimator}", args.estimator)) if on
    )  # fmt: skip
    print(f"{what}: {runs} runs in {args.seconds:g} s, {total} samples")
    compiled = sum(v for k, v in shares.items() if k.startswith("[numba]"))
    print(f"in numba's compiled code: {100 * compiled / max(total, 1):.1f} %")
    for name, count in shares.most_common(args.top):
        print(f"{100 * count / total:6.2f} %  {name}")


if __name__ == "__main__":
    main()
