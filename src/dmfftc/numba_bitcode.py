"""A cached numba kernel's LLVM bitcode parsed only when a caller links it (a lean load).

A cached kernel's library holds its machine code and, for linking it into a caller that is
compiled later, its LLVM bitcode; numba parses that bitcode on every load (0.1 s of a warm
``dmfftc run paper-B``: the engine's 1.6 MB) though nothing links a loaded kernel unless a
new caller is compiled. :func:`_lean_unserialize` keeps the bitcode's bytes and parses them
when a caller first links the library (:func:`_module_for_linking`); the one thing numba
reads from the parsed module at load, the names of the symbols it defines, it reads from
the machine code's ELF symbol table instead (:func:`elf_defined_symbols`; a test checks the
two sets equal). Code that is not ELF (macOS, Windows) is loaded as numba does.

Installed by :func:`dmfftc.numba_startup.install` (through :func:`patch_codegen`).
"""

from __future__ import annotations

import struct
from typing import Any

__all__ = ["ELF_FUNCTION", "elf_defined_symbols", "elf_symbols", "patch_codegen"]

_ORIGINAL: dict[str, Any] = {}  # numba's functions that the patches call


#: One ELF64 symbol (``Elf64_Sym``, little-endian).
_ELF_SYMBOL = [("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"),
               ("value", "<u8"), ("size", "<u8")]  # fmt: skip
_ELF_NOT_SYMBOLS = (3, 4)  # STT_SECTION, STT_FILE: entries of the table that name no symbol


#: ``Elf64_Sym`` types: a function (``STT_FUNC``).
ELF_FUNCTION = 2


def elf_symbols(code: bytes) -> list[tuple[str, int, int]] | None:
    """``(name, type, size)`` of the symbols an ELF64 little-endian object defines, else None.

    ``type`` is the symbol's ``STT_*`` (``info & 0xF``: :data:`ELF_FUNCTION` for a function),
    ``size`` its size [bytes]. Read from the section headers and the symbol table
    (``SHT_SYMTAB``, 24-byte entries; a symbol with section index 0 is undefined) as the ELF
    specification lays them out: a format parse by hand, because no dependency of the
    package reads ELF and this runs on every load. ``None`` if ``code`` is not ELF64
    little-endian, has no symbol table, or a malformed one.
    """
    if len(code) < 64 or code[:4] != b"\x7fELF" or code[4] != 2 or code[5] != 1:
        return None  # not ELF64 little-endian
    try:
        return _elf_symbols(code)
    except (struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None  # a malformed table: numba's own load (which reads the bitcode)


def elf_defined_symbols(code: bytes) -> frozenset[str] | None:
    """Names of the symbols that an ELF64 little-endian object ``code`` defines, else ``None``.

    What numba's ``JitEngine._load_defined_symbols`` takes from the LLVM module the object was
    compiled from (its functions and global variables that are not declarations): the
    entries of :func:`elf_symbols` that name a symbol (not a section or the file).
    """
    symbols = elf_symbols(code)
    if symbols is None:
        return None
    return frozenset(name for name, kind, _ in symbols if kind not in _ELF_NOT_SYMBOLS)


def _elf_symbols(code: bytes) -> list[tuple[str, int, int]] | None:
    """The parse of :func:`elf_symbols`; ``None`` without a symbol table."""
    import numpy as np

    (shoff,) = struct.unpack_from("<Q", code, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", code, 0x3A)
    if shentsize < 64 or shoff + shnum * shentsize > len(code):
        return None
    sections = [struct.unpack_from("<IIQQQQII", code, shoff + i * shentsize) for i in range(shnum)]
    out: list[tuple[str, int, int]] = []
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
            first = int(entry["name"])
            name = strings[first : strings.index(b"\0", first)].decode()
            out.append((name, int(entry["info"]) & 0xF, int(entry["size"])))
    return out if tables else None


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


def patch_codegen() -> None:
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
