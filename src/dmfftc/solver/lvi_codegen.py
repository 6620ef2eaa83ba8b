"""Source generator of :mod:`dmfftc.solver.lvi_unrolled`: Eqs. (26)-(29) unrolled for fixed sizes.

:func:`dmfftc.solver.lvi.lvi_kernel` runs loops over ``n`` and ``p`` that numba compiles for any
size, with the vectors of an iteration in a workspace array. For the sizes of the package's
arms (``n`` = 6 or 7 joints, ``p`` = 3 to 5 rows of ``C``) an iteration is cheaper written out:
every entry of ``C``, ``x``, ``u`` and ``e`` a local scalar that LLVM keeps in a register, no
loop control, no store and reload through the workspace. numba cannot unroll a loop whose
bound is only known at run time and has no fixed-size arrays, and a function built by ``exec``
cannot use numba's on-disk cache, so the unrolled kernels are generated once, as source, into
a module of the package (hand-written kernel code, as numba needs, only produced by a program)::

    python -m dmfftc.solver.lvi_codegen  # rewrites src/dmfftc/solver/lvi_unrolled.py

(numba's cache of a caller, such as ``lvi_kernel`` in ``lvi.py``, is not invalidated when a
callee's file changes: :func:`main` therefore flushes the caches of ``lvi.py``'s kernels after
writing, and the compiled engine flushes every cached kernel of ``engine_modules.KERNEL_MODULES``
when one of those files changed.)

Every generated statement performs the operations of ``lvi_kernel``'s loops in the same order
(each sum left to right over the same terms, the same products, ``min``/``max`` clips and the
same division), so the iterates are the same floating-point numbers: the only difference is
that a sum no longer starts from ``0.0``, which can only turn a ``+0.0`` into ``-0.0``
(``0.0 + v == v`` for every other ``v``). ``tests/test_lvi_unrolled.py`` checks the values
equal (``==``) over random problems and warm starts, and that the module is this generator's
output.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["SIZES", "kernel_name", "kernel_source", "module_source"]

#: ``(n, p)`` pairs that get an unrolled kernel: 6-joint (Jaco2) and 7-joint (iiwa14, random
#: DH) arms on the position task (``m`` = 3) with 0, 1 or 2 locked joints.
SIZES: tuple[tuple[int, int], ...] = ((6, 3), (6, 4), (6, 5), (7, 3), (7, 4), (7, 5))

_WIDTH = 100  # ruff's line length (pyproject.toml)


def kernel_name(n: int, p: int) -> str:
    """Name of the unrolled kernel for ``n`` variables and ``p`` rows of ``C``."""
    return f"lvi_{n}x{p}"


def _assign(lines: list[str], indent: int, target: str, terms: list[str], op: str = "+") -> None:
    """Append ``target = t0 + t1 + …`` (a left-to-right sum), wrapped as ruff formats it."""
    pad = " " * indent
    one = f"{pad}{target} = " + f" {op} ".join(terms)
    if len(one) <= _WIDTH:
        lines.append(one)
        return
    lines.append(f"{pad}{target} = (")
    inner = f"{pad}    " + f" {op} ".join(terms)
    if len(inner) <= _WIDTH:
        lines.extend((inner, f"{pad})"))
        return
    lines.append(f"{pad}    {terms[0]}")
    lines.extend(f"{pad}    {op} {t}" for t in terms[1:])
    lines.append(f"{pad})")


def kernel_source(n: int, p: int) -> str:
    """Source of the unrolled :func:`~dmfftc.solver.lvi.lvi_kernel` for fixed ``n`` and ``p``."""
    rows, cols = range(p), range(n)
    out: list[str] = [
        "@njit(**LEAF)",
        f"def {kernel_name(n, p)}(C, d, lower, upper, y, iterations, tol):"
        "  # type: ignore[no-untyped-def]",
        f'    """``lvi_kernel`` for n = {n}, p = {p}: Eqs. (26)-(29), the same operations'
        ' unrolled."""',
    ]
    for j in rows:
        out.append("    " + ", ".join(f"c{j}{i}" for i in cols) + f" = C[{j}]")
    # d, the bounds and y by index, as the loops read them (any longer tail is ignored)
    out.extend(f"    d{j} = d[{j}]" for j in rows)
    for i in cols:  # y ← P_Ω(y)
        out.append(f"    lo{i} = lower[{i}]")
        out.append(f"    hi{i} = upper[{i}]")
        out.append(f"    x{i} = min(max(y[{i}], lo{i}), hi{i})")
    out.extend(f"    u{j} = y[{n + j}]" for j in rows)
    out.append("    tol2 = tol * tol")
    out.append("    k = 0")
    out.append("    while True:")
    out.append("        # Eq. (26): w_x = x − Cᵀu, e = [x − clip(Cᵀu); Cx − d], ‖e‖²")
    for i in cols:
        _assign(out, 8, f"a{i}", [f"c{j}{i} * u{j}" for j in rows])
    for j in rows:
        _assign(out, 8, f"eu{j}", [f"-d{j}"] + [f"c{j}{i} * x{i}" for i in cols])
    for i in cols:
        out.append(f"        ex{i} = x{i} - min(max(a{i}, lo{i}), hi{i})")
        out.append(f"        wx{i} = x{i} - a{i}")
    _assign(out, 8, "ee", [f"eu{j} * eu{j}" for j in rows] + [f"ex{i} * ex{i}" for i in cols])
    out.append("        if not (k < iterations and ee > tol2):")
    out.append("            break")
    out.append("        # Cᵀe_u, C e_x and ‖(Qᵀ + I)e‖², Eq. (29)")
    for i in cols:
        _assign(out, 8, f"cte{i}", [f"c{j}{i} * eu{j}" for j in rows])
    for j in rows:
        _assign(out, 8, f"ce{j}", [f"c{j}{i} * ex{i}" for i in cols])
    for i in cols:
        out.append(f"        t{i} = 2.0 * ex{i} + cte{i}")
    for j in rows:
        out.append(f"        s{j} = eu{j} - ce{j}")
    _assign(out, 8, "den", [f"t{i} * t{i}" for i in cols] + [f"s{j} * s{j}" for j in rows])
    out.append("        if not den > 0.0:")
    out.append("            break")
    out.append("        rho = ee / den")
    out.append("        # y ← P_Ω(y − ρ g), g = Qᵀe + (Qy + z), Eqs. (27)-(28)")
    for i in cols:
        out.append(f"        x{i} = min(max(x{i} - rho * (ex{i} + cte{i} + wx{i}), lo{i}), hi{i})")
    for j in rows:
        out.append(f"        u{j} -= rho * s{j}")
    out.append("        k += 1")
    for i in cols:
        out.append(f"    y[{i}] = x{i}")
    for j in rows:
        out.append(f"    y[{n + j}] = u{j}")
    finite = [f"math.isfinite(x{i})" for i in cols] + [f"math.isfinite(u{j})" for j in rows]
    _assign(out, 4, "finite", finite, "and")
    out.append("    return k, math.sqrt(ee), finite")
    return "\n".join(out) + "\n"


def module_source() -> str:
    """Source of :mod:`dmfftc.solver.lvi_unrolled` for every pair of :data:`SIZES`."""
    head = [
        '"""Eqs. (26)-(29) unrolled for fixed sizes, GENERATED by :mod:`.lvi_codegen`.',
        "",
        "Do not edit: run ``python -m dmfftc.solver.lvi_codegen`` (a test checks that this file",
        "is its output). Each kernel is :func:`dmfftc.solver.lvi.lvi_kernel` for one ``(n, p)``",
        "without the workspace; :func:`~dmfftc.solver.lvi.lvi_kernel` dispatches to them.",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "import math",
        "",
        "from numba import njit",
        "",
        "from dmfftc.kernel_options import LEAF",
        "",
        "__all__ = [" + ", ".join(f'"{kernel_name(n, p)}"' for n, p in SIZES) + ', "lvi_fixed"]',
    ]
    body = ["\n".join(head) + "\n"]
    body.extend(kernel_source(n, p) for n, p in SIZES)
    body.append(_dispatch_source())
    return "\n\n".join(body)


def _dispatch_source() -> str:
    """Source of ``lvi_fixed``: the unrolled kernel of ``C``'s shape, if there is one."""
    out = [
        "@njit(**LEAF)",
        "def lvi_fixed(C, d, lower, upper, y, iterations, tol):  # type: ignore[no-untyped-def]",
        '    """Run the unrolled kernel of ``C.shape``; ``(False, 0, 0.0, True)`` if none."""',
        "    p, n = C.shape",
    ]
    for n in sorted({n for n, _ in SIZES}):
        out.append(f"    if n == {n}:")
        for p in sorted(p for m, p in SIZES if m == n):
            out.append(f"        if p == {p}:")
            call = f"{kernel_name(n, p)}(C, d, lower, upper, y, iterations, tol)"
            out.append(f"            k, r, f = {call}")
            out.append("            return True, k, r, f")
    out.append("    return False, 0, 0.0, True")
    return "\n".join(out) + "\n"


def main() -> None:
    """Write :mod:`dmfftc.solver.lvi_unrolled` beside this file."""
    path = Path(__file__).with_name("lvi_unrolled.py")
    path.write_text(module_source(), encoding="utf-8")
    print(f"wrote {path}", file=sys.stderr)
    from dmfftc.kernel_cache import cached_functions

    for cache in cached_functions(("dmfftc.solver.lvi",)):  # they hold the previous code
        cache.flush()


if __name__ == "__main__":
    main()
