"""numba's cached kernels loaded without numba's costly start-up step (a warm run starts faster).

numba loads a cached kernel (``cache=True``) in ``Cache.load_overload``, whose first act is
``target_context.refresh()``: it imports and registers every typing and lowering module numba
has (about 150 modules, ``numba.np.arraymath`` among them, whose BLAS check imports
``scipy.linalg``; 0.25-0.5 s of a 1 s ``dmfftc run paper-B``). That step serves *compiling*;
loading machine code that is already compiled needs only numba's runtime (NRT: loaded code
calls it to allocate arrays). :func:`install` makes ``load_overload`` initialise the runtime
and load; on a cache miss numba compiles as before, and its compiler refreshes both contexts
itself (``CompilerBase.__init__``), so a cold cache behaves exactly as without this module.

A loaded kernel still imports the numba modules its helpers come from (their globals), among
them ``numba.np.arraymath``, whose import-time BLAS check imports ``scipy.linalg`` (0.1-0.3 s)
only to learn whether ``scipy.linalg.cython_blas`` exists. While that module is executed the
check looks for the extension's file instead; numba's BLAS users (``np.dot``, ``np.linalg``)
keep the real check, which runs when they are compiled, and the runtime imports the extension
when compiled code first calls BLAS.

Two more steps of a load are made lean in :mod:`dmfftc.numba_bitcode` (a cached kernel's
LLVM bitcode parsed only when it is linked) and :mod:`dmfftc.numba_lean_load` (no numba
helper module, ``numpy.ma`` or ``yaml`` imported for nothing, numba's runtime module
cached).

These are installed by import hooks when numba imports those modules (so that installing
does not import numba), by the ``dmfftc`` command (:mod:`dmfftc.console`) for its own
process; ``import dmfftc`` does not patch numba in a library user's process (call
:func:`install` to opt in), only where numba has the functions described above;
``DMFFTC_NUMBA_FULL_STARTUP=1`` turns them off (numba's own path, for a comparison or a bug
report).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

from dmfftc import numba_bitcode, numba_lean_load
from dmfftc.numba_bitcode import elf_defined_symbols
from dmfftc.numba_lean_load import runtime_from_cache

if TYPE_CHECKING:
    from importlib.machinery import ModuleSpec

__all__ = ["ENV_OFF", "elf_defined_symbols", "install", "installed", "runtime_from_cache"]

#: Set to ``1`` to keep numba's own start-up (refresh of every registry before a cache load).
ENV_OFF = "DMFFTC_NUMBA_FULL_STARTUP"
_CACHING = "numba.core.caching"
_ARRAYMATH = "numba.np.arraymath"
_CONFIG = "numba.core.config"
_STATE = {"installed": False}


def installed() -> bool:
    """Whether numba's cache loads go through :func:`_lean_load_overload` in this process."""
    return _STATE["installed"]


def _lean_load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """``Cache.load_overload`` without the registry refresh: the runtime, then the load."""
    from numba.core.runtime import nrt

    with numba_lean_load.runtime_cached_in(getattr(self, "_cache_path", None)):
        nrt.rtsys.initialize(target_context)  # once per process; then it returns at once
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)
    return None  # the guard swallowed an I/O error: a miss, as in numba


def _blas_file_exists() -> bool:
    """Whether ``scipy.linalg.cython_blas`` is on disk (without importing ``scipy.linalg``)."""
    import importlib.machinery
    import importlib.util

    spec = importlib.util.find_spec("scipy")  # numba imported scipy itself; cheap
    for folder in getattr(spec, "submodule_search_locations", None) or ():
        linalg = os.path.join(folder, "linalg")
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            if os.path.isfile(os.path.join(linalg, "cython_blas" + suffix)):
                return True
    return False


def _run_arraymath(run: Any, module: ModuleType) -> None:
    """Execute ``numba.np.arraymath`` with its BLAS check looking for the file (see above)."""
    from numba.np import linalg

    real = getattr(linalg, "ensure_blas", None)
    if real is None:
        run(module)
        return

    def ensure_blas() -> None:
        if not _blas_file_exists():
            real()  # numba's own check and message

    linalg.ensure_blas = ensure_blas
    try:
        run(module)
    finally:
        linalg.ensure_blas = real


def _patch(caching: ModuleType) -> None:
    """Replace ``Cache.load_overload`` in numba's ``caching`` module, if it is the known one."""
    cache = getattr(caching, "Cache", None)
    needed = ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")
    if cache is None or not all(hasattr(cache, name) for name in needed):
        return  # another numba: keep its own path
    cache.load_overload = _lean_load_overload
    numba_bitcode.patch_codegen()
    numba_lean_load.patch()
    _STATE["installed"] = True


class _Hook:
    """Wraps the execution of numba's caching, arraymath and config modules when imported.

    A meta path finder (``importlib.abc.MetaPathFinder``'s protocol, not its class, whose
    import would cost ``import dmfftc`` more than the rest of it).
    """

    def __init__(self) -> None:
        self.pending = {_CACHING, _ARRAYMATH, _CONFIG}

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if fullname not in self.pending:
            return None
        self.pending.discard(fullname)
        if not self.pending:
            sys.meta_path[:] = [f for f in sys.meta_path if f is not self]
        spec = self._next_spec(fullname, path, target)
        loader = getattr(spec, "loader", None)
        if spec is None or loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            if fullname == _ARRAYMATH:
                _run_arraymath(run, module)
            elif fullname == _CONFIG:
                numba_lean_load.run_config(run, module)
            else:
                run(module)
                _patch(module)

        loader.exec_module = exec_module
        return spec

    def _next_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None
    ) -> ModuleSpec | None:
        """The spec the finders after this one give (the import system's own search)."""
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                return spec
        return None


def install() -> None:
    """Make numba load cached kernels without its registry refresh (see the module's doc).

    Cheap and idempotent: patches numba now if its caching module is already imported, else
    when it is. Does nothing when ``DMFFTC_NUMBA_FULL_STARTUP=1``.
    """
    if os.environ.get(ENV_OFF, "") == "1" or _STATE["installed"]:
        return
    if any(isinstance(f, _Hook) for f in sys.meta_path):
        return
    hook = _Hook()
    caching = sys.modules.get(_CACHING)
    if caching is not None:  # numba was imported before dmfftc
        _patch(caching)
        hook.pending.discard(_CACHING)
    for imported in (_ARRAYMATH, _CONFIG):
        if imported in sys.modules:
            hook.pending.discard(imported)
    if hook.pending:
        sys.meta_path.insert(0, hook)
