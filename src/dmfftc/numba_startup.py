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

A cached kernel's library holds its machine code and, for linking it into a caller that is
compiled later, its LLVM bitcode; numba parses that bitcode on every load (0.1 s of a warm
``dmfftc run paper-B``: the engine's 1.6 MB) though nothing links a loaded kernel unless a
new caller is compiled. :func:`_lean_unserialize` keeps the bitcode's bytes and parses them
when a caller first links the library (:func:`_module_for_linking`); the one thing numba
reads from the parsed module at load, the names of the symbols it defines, it reads from
the machine code's ELF symbol table instead (:func:`elf_defined_symbols`; a test checks the
two sets equal). Code that is not ELF (macOS, Windows) is loaded as numba does.

Two more imports serve nothing a loaded kernel does. Unpickling a kernel's environment
(``numba.core.environment._rebuild_env``) imports the module the environment is named after,
for its globals dict; numba's own helpers (``np.empty``, ``np.dot``: ``numba.np.arrayobj``,
``numba.np.linalg``, ...) thus cost 0.05-0.08 s of imports. Only object-mode code reads an
environment's globals (``PyLower``); numba's helpers are nopython, so their environment gets
``{"__name__": module}`` while that module is not imported (:func:`_lazy_rebuild_env`;
``consts``, which nopython code reads, as numba sets them). And numba types an array in
Python (``_typeof_ndarray``) with ``isinstance(val, np.ma.MaskedArray)`` first, which imports
``numpy.ma`` (0.01 s) though no exact ``ndarray`` can be one; for those the same function
runs with ``np.ma.MaskedArray`` read as a class no value is an instance of
(:func:`_lean_typeof_ndarray`).

These are installed by import hooks when numba imports those modules (so that installing
does not import numba), by the ``dmfftc`` command (:mod:`dmfftc.console`) for its own
process; ``import dmfftc`` does not patch numba in a library user's process (call
:func:`install` to opt in), only where numba has the functions described above;
``DMFFTC_NUMBA_FULL_STARTUP=1`` turns them off (numba's own path, for a comparison or a bug
report).
"""

from __future__ import annotations

import os
import struct
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    from importlib.machinery import ModuleSpec

__all__ = ["ENV_OFF", "elf_defined_symbols", "install", "installed", "runtime_from_cache"]

#: Set to ``1`` to keep numba's own start-up (refresh of every registry before a cache load).
ENV_OFF = "DMFFTC_NUMBA_FULL_STARTUP"
_CACHING = "numba.core.caching"
_ARRAYMATH = "numba.np.arraymath"
_STATE = {"installed": False}
_ORIGINAL: dict[str, Any] = {}  # numba's functions that the patches call
#: The cache folder of the kernel being loaded (where the runtime's module is cached), and
#: whether this process loaded that module from there.
_RUNTIME: dict[str, Any] = {"folder": None, "loaded": False}


def installed() -> bool:
    """Whether numba's cache loads go through :func:`_lean_load_overload` in this process."""
    return _STATE["installed"]


def _lean_load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """``Cache.load_overload`` without the registry refresh: the runtime, then the load."""
    from numba.core.runtime import nrt

    # the runtime's module is cached beside the kernel (_cached_runtime)
    _RUNTIME["folder"] = getattr(self, "_cache_path", None)
    try:
        nrt.rtsys.initialize(target_context)  # once per process; then it returns at once
    finally:
        _RUNTIME["folder"] = None
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)
    return None  # the guard swallowed an I/O error: a miss, as in numba


#: One ELF64 symbol (``Elf64_Sym``, little-endian).
_ELF_SYMBOL = [("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"),
               ("value", "<u8"), ("size", "<u8")]  # fmt: skip
_ELF_NOT_SYMBOLS = (3, 4)  # STT_SECTION, STT_FILE: entries of the table that name no symbol


def elf_defined_symbols(code: bytes) -> frozenset[str] | None:
    """Names of the symbols that an ELF64 little-endian object ``code`` defines, else ``None``.

    What numba's ``JitEngine._load_defined_symbols`` takes from the LLVM module the object was
    compiled from (its functions and global variables that are not declarations). Read from
    the section headers and the symbol table (``SHT_SYMTAB``, 24-byte entries; a symbol with
    section index 0 is undefined) as the ELF specification lays them out: a format parse
    by hand, because no dependency of the package reads ELF and this runs on every load.
    """
    if len(code) < 64 or code[:4] != b"\x7fELF" or code[4] != 2 or code[5] != 1:
        return None  # not ELF64 little-endian
    try:
        return _elf_symbols(code)
    except (struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None  # a malformed table: numba's own load (which reads the bitcode)


def _elf_symbols(code: bytes) -> frozenset[str] | None:
    """The parse of :func:`elf_defined_symbols`; ``None`` without a symbol table."""
    import numpy as np

    (shoff,) = struct.unpack_from("<Q", code, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", code, 0x3A)
    if shentsize < 64 or shoff + shnum * shentsize > len(code):
        return None
    sections = [struct.unpack_from("<IIQQQQII", code, shoff + i * shentsize) for i in range(shnum)]
    names: set[str] = set()
    dtype = np.dtype(_ELF_SYMBOL)
    tables = 0
    for _, kind, _, _, offset, size, link, _ in sections:
        if kind != 2 or link >= shnum:  # SHT_SYMTAB, and its string table
            continue
        tables += 1
        start, length = sections[link][4], sections[link][5]
        strings = code[start : start + length]
        table = np.frombuffer(code, dtype=dtype, count=size // dtype.itemsize, offset=offset)
        for entry in table[(table["shndx"] != 0) & (table["name"] != 0)]:
            if (int(entry["info"]) & 0xF) in _ELF_NOT_SYMBOLS:
                continue
            first = int(entry["name"])
            names.add(strings[first : strings.index(b"\0", first)].decode())
    return frozenset(names) if tables else None


def _lean_unserialize(cls: Any, codegen: Any, state: Any) -> Any:
    """``CPUCodeLibrary._unserialize`` with the bitcode of an ``object`` library parsed lazily."""
    name, kind, data = state
    defined = getattr(getattr(codegen, "_engine", None), "_defined_symbols", None)
    symbols = elf_defined_symbols(data[0]) if kind == "object" else None
    if symbols is None or not isinstance(defined, set):
        return _ORIGINAL["_unserialize"](cls, codegen, state)
    object_code, bitcode = data
    self = codegen.create_library(name)
    self.enable_object_caching()
    self._set_compiled_object(object_code)
    self._dmfftc_bitcode = bitcode  # parsed by _module_for_linking, if ever
    self._finalize_final_module()
    defined |= symbols  # what numba's _load_defined_symbols adds from the parsed bitcode
    return self


def _module_for_linking(self: Any) -> Any:
    """``CPUCodeLibrary._get_module_for_linking``, parsing a lazily loaded library's bitcode."""
    bitcode = self.__dict__.pop("_dmfftc_bitcode", None)
    if bitcode is not None and self._shared_module is None:
        import llvmlite.binding as ll

        self._shared_module = ll.parse_bitcode(bitcode)
    return _ORIGINAL["_get_module_for_linking"](self)


def _patch_codegen() -> None:
    """Make cached libraries parse their bitcode when linked, if numba's codegen is known."""
    from numba.core import codegen

    library = getattr(codegen, "CPUCodeLibrary", None)
    engine = getattr(codegen, "JitEngine", None)
    needed = ("_unserialize", "_get_module_for_linking", "_set_compiled_object",
              "enable_object_caching", "_finalize_final_module")  # fmt: skip
    if library is None or engine is None or not all(hasattr(library, n) for n in needed):
        return
    if not hasattr(engine, "_load_defined_symbols") or "_unserialize" in _ORIGINAL:
        return
    _ORIGINAL["_unserialize"] = library.__dict__["_unserialize"].__func__
    _ORIGINAL["_get_module_for_linking"] = library._get_module_for_linking
    library._unserialize = classmethod(_lean_unserialize)
    library._get_module_for_linking = _module_for_linking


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


def _patch(caching: ModuleType) -> None:
    """Replace ``Cache.load_overload`` in numba's ``caching`` module, if it is the known one."""
    cache = getattr(caching, "Cache", None)
    needed = ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")
    if cache is None or not all(hasattr(cache, name) for name in needed):
        return  # another numba: keep its own path
    cache.load_overload = _lean_load_overload
    _patch_codegen()
    _patch_environment()
    _patch_typeof()
    _patch_runtime()
    _STATE["installed"] = True


class _Hook:
    """Wraps the execution of numba's caching and arraymath modules when they are imported.

    A meta path finder (``importlib.abc.MetaPathFinder``'s protocol, not its class, whose
    import would cost ``import dmfftc`` more than the rest of it).
    """

    def __init__(self) -> None:
        self.pending = {_CACHING, _ARRAYMATH}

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
    if _ARRAYMATH in sys.modules:
        hook.pending.discard(_ARRAYMATH)
    if hook.pending:
        sys.meta_path.insert(0, hook)
