"""kernel_cache.refresh_kernel_cache: stale callee code is flushed, fresh code is kept.

Two kernels (``g`` and ``h``, as the fast engine's and the campaign's) compile in the same
callee module ``pa``. The check reads numba's on-disk index of each function (``*.nbi``; a
flush empties it, so the next call compiles again) through numba's private
``IndexDataCacheFile`` (there is no public API for it).
"""

from __future__ import annotations

import importlib
import sys

import pytest

from dmfftc.kernel_cache import refresh_kernel_cache

refresh = refresh_kernel_cache.__wrapped__  # the uncached function: one call per check

CALLEE = "from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n"
KERNEL = (
    "from numba import njit\n\nfrom {pkg}.pa import f\n\n\n"
    "@njit(cache=True)\ndef {name}(x):\n    return f(x) * 2\n"
)


def _cached(dispatcher) -> int:
    """How many compiled versions of ``dispatcher`` its on-disk cache index holds."""
    return len(dispatcher._cache._cache_file._load_index())


@pytest.fixture
def package(tmp_path, monkeypatch):
    pkg = "kc_pkg"
    root = tmp_path / pkg
    root.mkdir()
    (root / "__init__.py").write_text("")
    (root / "pa.py").write_text(CALLEE)
    (root / "pg.py").write_text(KERNEL.format(pkg=pkg, name="g"))
    (root / "ph.py").write_text(KERNEL.format(pkg=pkg, name="h"))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield pkg, root
    for name in [m for m in sys.modules if m == pkg or m.startswith(pkg + ".")]:
        del sys.modules[name]


def test_a_second_kernel_keeps_the_callees_the_first_one_compiled(package):
    """First use of ``h`` under unchanged sources: ``g`` and ``f`` stay cached (before, this
    flushed them, and a fresh install compiled the fast engine twice)."""
    pkg, _ = package
    pa = importlib.import_module(f"{pkg}.pa")
    pg = importlib.import_module(f"{pkg}.pg")
    ph = importlib.import_module(f"{pkg}.ph")
    modules = (f"{pkg}.pa", f"{pkg}.pg", f"{pkg}.ph")
    refresh((("g", pg.g),), modules)
    assert pg.g(1) == 4
    assert pa.f(1) == 2
    assert _cached(pa.f) == 1 and _cached(pg.g) == 1, "numba did not cache g and f"
    refresh((("h", ph.h),), modules)  # h's first use: no sidecar of its own yet
    assert _cached(pa.f) == 1 and _cached(pg.g) == 1
    assert ph.h(2) == 6
    assert pa.f(0) == 1


def test_a_changed_callee_source_flushes_every_cached_kernel(package):
    """A new stamp (a callee's file changed): the callees' and the kernel's caches go."""
    pkg, root = package
    pg = importlib.import_module(f"{pkg}.pg")
    ph = importlib.import_module(f"{pkg}.ph")
    modules = (f"{pkg}.pa", f"{pkg}.pg", f"{pkg}.ph")
    refresh((("g", pg.g), ("h", ph.h)), modules)
    assert pg.g(1) == 4 and ph.h(1) == 4
    assert _cached(pg.g) == 1 and _cached(ph.h) == 1
    with (root / "pa.py").open("a") as fh:  # f's code, compiled into g and h, changes
        fh.write("# changed\n")
    refresh((("h", ph.h),), modules)
    assert _cached(pg.g) == 0 and _cached(ph.h) == 0  # numba alone would keep both
