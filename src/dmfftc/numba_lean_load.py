"""What a cached numba kernel's load does for nothing, left out (a lean load).

Two imports of a load serve nothing a loaded kernel does. Unpickling a kernel's environment
(``numba.core.environment._rebuild_env``) imports the module the environment is named after,
for its globals dict; numba's own helpers (``np.empty``, ``np.dot``: ``numba.np.arrayobj``,
``numba.np.linalg``, ...) thus cost 0.05-0.08 s of imports. Only object-mode code reads an
environment's globals (``PyLower``); numba's helpers are nopython, so their environment gets
``{"__name__": module}`` while that module is not imported (:func:`_lazy_rebuild_env`;
``consts``, which nopython code reads, as numba sets them). And numba types an array in
Python (``_typeof_ndarray``) with ``isinstance(val, np.ma.MaskedArray)`` first, which imports
``numpy.ma`` (0.01 s) though no exact ``ndarray`` can be one; for those the same function
runs with ``np.ma.MaskedArray`` read as a class no value is an instance of
(:func:`_lean_typeof_ndarray`; ``np.median`` imports it too, so the run's summary takes
:func:`dmfftc.result.median`).

And numba compiles its runtime's LLVM module in every process that initialises the runtime
(20-35 ms); :func:`_cached_runtime` keeps its machine code beside the kernels'. Its config
module imports ``yaml`` (10-20 ms) to read a ``.numba_config.yaml`` in the working
directory; without that file :func:`run_config` lets it see no ``yaml`` and then gives it
one that is imported when first used (a file written later and ``reload_config()``).

Installed by :func:`dmfftc.numba_startup.install` (through :func:`patch`).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any, cast

__all__ = ["patch", "run_config", "runtime_cached_in", "runtime_from_cache"]

_ORIGINAL: dict[str, Any] = {}  # numba's functions that the patches call
#: The cache folder of the kernel being loaded (where the runtime's module is cached), and
#: whether this process loaded that module from there.
_RUNTIME: dict[str, Any] = {"folder": None, "loaded": False}


def patch() -> None:
    """Install the three patches of this module where numba has the functions they replace."""
    _patch_environment()
    _patch_typeof()
    _patch_runtime()


@contextlib.contextmanager
def runtime_cached_in(folder: str | None) -> Iterator[None]:
    """Within: numba's runtime module, if initialised, is read from (or written to) ``folder``."""
    _RUNTIME["folder"] = folder
    try:
        yield
    finally:
        _RUNTIME["folder"] = None


class _NoYaml:
    """A meta path finder under which ``import yaml`` fails (see :func:`run_config`)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> None:
        if fullname == "yaml" or fullname.startswith("yaml."):
            raise ModuleNotFoundError(f"{fullname} (imported when numba reads a config file)")
        return None


class _LazyYaml:
    """``yaml`` for numba's config module, imported on first use."""

    def __getattr__(self, name: str) -> Any:
        import yaml

        return getattr(yaml, name)


def run_config(run: Any, module: Any) -> None:
    """Execute ``numba.core.config`` (``run(module)``) without importing ``yaml`` for nothing.

    numba reads ``.numba_config.yaml`` of the working directory at import (and again on
    ``reload_config()``), and imports ``yaml`` for it whether the file is there or not.
    Without the file (and with ``yaml`` installed, not yet imported) the module runs with
    ``import yaml`` failing, then gets ``_HAVE_YAML = True`` and a ``yaml`` imported when
    used: the same settings, ``yaml`` not imported.
    """
    import importlib.util

    if "yaml" in sys.modules or os.path.isfile(".numba_config.yaml"):
        run(module)
        return
    if importlib.util.find_spec("yaml") is None:
        run(module)
        return
    blocker = _NoYaml()
    sys.meta_path.insert(0, blocker)
    try:
        run(module)
    finally:
        sys.meta_path.remove(blocker)
    if getattr(module, "_HAVE_YAML", None) is False and "yaml" not in vars(module):
        module.yaml = _LazyYaml()
        module._HAVE_YAML = True


def _lazy_rebuild_env(modname: Any, consts: Any, env_name: str) -> Any:
    """``numba.core.environment._rebuild_env``; a numba helper's module is not imported for it.

    Pickles name it as numba's own (``__module__``, ``__qualname__`` below), so cache files
    written in this process load in any other.
    """
    from numba.core import environment

    env = environment.lookup_environment(env_name)
    if env is not None:
        return env
    if not (isinstance(modname, str) and modname.startswith("numba.")) or modname in sys.modules:
        return _ORIGINAL["_rebuild_env"](modname, consts, env_name)
    env = environment.Environment({"__name__": modname})  # read by can_cache and __reduce__
    env.consts[:] = consts
    env.env_name = env_name
    environment.Environment._memo[env_name] = env
    return env


_lazy_rebuild_env.__module__ = "numba.core.environment"
_lazy_rebuild_env.__qualname__ = "_rebuild_env"


class _NumpyWithoutMa:
    """``numpy`` as :func:`_lean_typeof_ndarray`'s copy of numba's function reads it."""

    class ma:  # noqa: N801 - stands for the module ``numpy.ma``
        class MaskedArray:  # no exact ndarray is an instance of it, nor of numpy's
            pass

    def __getattr__(self, name: str) -> Any:
        import numpy

        return getattr(numpy, name)


def _patch_typeof() -> None:
    """Register :func:`_lean_typeof_ndarray` for ``np.ndarray``, if numba's function is known."""
    import types

    import numpy as np
    from numba.core.typing import typeof

    found = getattr(typeof, "_typeof_ndarray", None)
    registry = getattr(getattr(typeof, "typeof_impl", None), "registry", {})
    if not isinstance(found, types.FunctionType) or registry.get(np.ndarray) is not found:
        return
    original = cast(types.FunctionType, found)  # mypy does not narrow this isinstance
    if "np" not in original.__code__.co_names:
        return
    names = {**original.__globals__, "np": _NumpyWithoutMa()}
    copy = types.FunctionType(original.__code__, names, original.__name__,
                              original.__defaults__, original.__closure__)  # fmt: skip
    _ORIGINAL["_typeof_ndarray"] = original
    _ORIGINAL["_typeof_exact_ndarray"] = copy
    typeof.typeof_impl.register(np.ndarray)(_lean_typeof_ndarray)


def _lean_typeof_ndarray(val: Any, c: Any) -> Any:
    """numba's ``_typeof_ndarray``, without importing ``numpy.ma`` for an exact ``ndarray``."""
    import numpy as np

    if type(val) is np.ndarray:
        return _ORIGINAL["_typeof_exact_ndarray"](val, c)
    return _ORIGINAL["_typeof_ndarray"](val, c)  # a subclass: numba's own test


def runtime_from_cache() -> bool:
    """Whether this process loaded numba's runtime module from :func:`_cached_runtime`'s file."""
    return bool(_RUNTIME["loaded"])


def _cached_runtime(ctx: Any) -> Any:
    """``nrtdynmod.compile_nrt_functions``, its machine code kept in the kernels' cache folder.

    numba compiles its runtime's LLVM module (``NRT_incref``, ``NRT_decref``, ...; 3 kB of
    IR) in every process that initialises the runtime: 20-35 ms of a warm run. The file is
    named by a hash of that IR, numba's and llvmlite's versions and the codegen's triple,
    CPU and features (``magic_tuple``, what numba's own index checks), so another numba or
    CPU never reads it. Anything unreadable compiles as numba does, and the file is written
    again (atomically). Outside a cache load (no folder known) numba's own function runs.
    """
    import hashlib
    import pickle

    import llvmlite
    import numba
    from numba.core.runtime import nrtdynmod

    folder = _RUNTIME["folder"]
    if not folder:
        return _ORIGINAL["compile_nrt_functions"](ctx)
    ir_module, library = nrtdynmod.create_nrt_module(ctx)
    codegen = ctx.codegen()
    key = hashlib.sha256(
        repr((numba.__version__, llvmlite.__version__, codegen.magic_tuple())).encode()
        + str(ir_module).encode()
    ).hexdigest()[:20]
    path = os.path.join(folder, f"dmfftc-runtime-{key}.nbo")
    try:
        with open(path, "rb") as fh:
            state = pickle.load(fh)
        loaded = codegen.unserialize_library(state)
    except Exception:  # no file, or any corruption (pickle, LLVM): compile as numba does
        loaded = None
    if loaded is not None and loaded.name == library.name:
        _RUNTIME["loaded"] = True
        return loaded
    library.enable_object_caching()  # keeps the object code to write (2 kB)
    library.add_ir_module(ir_module)
    library.finalize()
    try:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "wb") as fh:
            pickle.dump(library.serialize_using_object_code(), fh)
        os.replace(tmp, path)
    except OSError:  # a read-only cache folder: the next process compiles again
        pass
    return library


def _patch_runtime() -> None:
    """Make numba's runtime module come from :func:`_cached_runtime`, if numba's is known."""
    from numba.core.runtime import nrt, nrtdynmod

    needed = ("create_nrt_module", "compile_nrt_functions")
    if "compile_nrt_functions" in _ORIGINAL or not all(hasattr(nrtdynmod, n) for n in needed):
        return
    if not hasattr(nrt.rtsys, "_init"):
        return
    _ORIGINAL["compile_nrt_functions"] = nrtdynmod.compile_nrt_functions
    nrtdynmod.compile_nrt_functions = _cached_runtime


def _patch_environment() -> None:
    """Replace ``numba.core.environment._rebuild_env``, if it is the known one."""
    from numba.core import environment

    original = getattr(environment, "_rebuild_env", None)
    needed = ("Environment", "lookup_environment")
    if (
        original is None
        or "_rebuild_env" in _ORIGINAL
        or not all(hasattr(environment, n) for n in needed)
    ):
        return
    _ORIGINAL["_rebuild_env"] = original
    environment._rebuild_env = _lazy_rebuild_env
