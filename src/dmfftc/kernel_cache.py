"""numba's on-disk cache of the compiled loops, kept in step with the sources compiled into them.

numba invalidates its cache of a function when that function's own file changes, not when a
callee's does; the loops of :mod:`dmfftc.engine` and :mod:`dmfftc.batch` compile in kernels
of many modules, so their caches are stamped with a hash of those modules' sources.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import sys
import threading
from pathlib import Path
from typing import Any

__all__ = ["cached_functions", "refresh_kernel_cache"]

#: One refresh at a time: campaign threads may build their first solver at the same moment.
_LOCK = threading.Lock()


@functools.cache
def refresh_kernel_cache(kernels: tuple[tuple[str, Any], ...], modules: tuple[str, ...]) -> None:
    """Flush numba's cache of ``kernels`` if one of ``modules`` (compiled into them) changed.

    numba invalidates a cached function when its own file changes, not when a callee's does.
    The sources of ``modules`` are hashed into a stamp kept beside each cached kernel
    (``engine.<kernel>.py3X.deps``); a different stamp empties that kernel's cache index,
    and those of every cached numba function of ``modules`` (a recompiled kernel takes its
    callees' compiled code from their own caches, which may hold code of a callee's callee
    that changed since), so everything is compiled again (tens of seconds) instead of
    running stale code. Done once per process and set of kernels, before the first call.

    The callees are flushed once per stamp (``callees.py3X.deps`` records the last): a kernel
    seen for the first time under sources whose callees were already flushed (another kernel
    of the same ``modules`` compiled since) keeps their fresh caches. Before, the campaign
    kernel's first use flushed the fast engine's just-compiled kernels, so a fresh install
    compiled the engine twice (``dmfftc warmup`` twice: 307 s, then 128 s again). Every
    caller passes the same ``modules`` (:data:`dmfftc.engine_modules.KERNEL_MODULES`), so
    they share one stamp.

    Args:
        kernels: ``(name, dispatcher)`` pairs (``cache=True`` numba functions).
        modules: Names of the modules whose functions they compile in.
    """
    with _LOCK:
        _refresh(kernels, modules)


def _refresh(kernels: tuple[tuple[str, Any], ...], modules: tuple[str, ...]) -> None:
    """The body of :func:`refresh_kernel_cache` (under its lock)."""
    digest = hashlib.sha256()
    for name in modules:
        digest.update(Path(sys.modules[name].__file__ or "").read_bytes())
    stamp = digest.hexdigest()
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    callees_flushed = False
    for name, kernel in kernels:
        cache: Any = getattr(kernel, "_cache", None)  # numba's FunctionCache of the dispatcher
        if cache is None or cache.cache_path is None:
            continue
        sidecar = Path(cache.cache_path) / f"engine.{name}.{tag}.deps"
        marker = Path(cache.cache_path) / f"callees.{tag}.deps"  # callees flushed for a stamp
        try:
            if not sidecar.is_file() or sidecar.read_text() != stamp:
                fresh = marker.is_file() and marker.read_text() == stamp
                if not (callees_flushed or fresh):
                    for callee in cached_functions(modules):
                        callee.flush()
                    marker.write_text(stamp)
                callees_flushed = True
                cache.flush()
                sidecar.write_text(stamp)
        except OSError:  # a read-only cache: numba then recompiles in every process anyway
            pass


def cached_functions(modules: tuple[str, ...]) -> list[Any]:
    """The disk caches (numba ``FunctionCache``) of the ``cache=True`` functions of ``modules``."""
    caches: dict[int, Any] = {}
    for name in modules:
        for value in vars(importlib.import_module(name)).values():
            cache = getattr(value, "_cache", None)
            if getattr(cache, "cache_path", None) is not None and hasattr(cache, "flush"):
                caches[id(cache)] = cache
    return list(caches.values())
