"""Start-up: ``import dmfftc`` stays light, public names load on use, numba's lean cache loads.

No timing is asserted (timings live in ``benchmarks/startup.py``): these tests check what a
process imports and that the lean cache loading gives the very results of numba's own.
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dmfftc
from dmfftc import numba_bitcode, numba_startup

SRC = str(Path(__file__).resolve().parents[1] / "src")
HEAVY = ("matplotlib", "scipy", "mujoco", "cyclonedds", "dask", "numba", "pydantic")


def _python(code: str, **env: str) -> str:
    """Run ``code`` in a fresh interpreter on this checkout's package; its stdout."""
    environ = {k: v for k, v in os.environ.items() if k != numba_startup.ENV_OFF}
    environ.update(PYTHONPATH=SRC, **env)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=environ, check=True)  # fmt: skip
    return out.stdout


def test_import_dmfftc_imports_no_heavy_library():
    """matplotlib, scipy, mujoco, cyclonedds, dask (and numba, which imports scipy) stay out."""
    code = (
        "import sys, json, dmfftc\n"
        f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})))"
    )
    assert json.loads(_python(code)) == []


def test_every_public_name_resolves_to_its_module_object():
    code = "import json, dmfftc as d\nprint(json.dumps([n for n in d.__all__ if getattr(d, n)]))"
    assert json.loads(_python(code)) == list(dmfftc.__all__)  # in a fresh interpreter too
    for name in dmfftc.__all__:
        value = getattr(dmfftc, name)
        if name in dmfftc._LAZY:  # the very object of the module it comes from
            assert value is getattr(sys.modules[dmfftc._LAZY[name]], name)
    assert set(dmfftc.__all__) <= set(dir(dmfftc))


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'dmfftc' has no attribute 'simulat'"):
        dmfftc.simulat  # noqa: B018
    assert not hasattr(dmfftc, "no_such_name")


def test_submodules_still_import_with_from():
    code = "from dmfftc import errors, robot\nprint(robot.jaco2().n, errors.ConfigError.__name__)"
    assert _python(code).split() == ["6", "ConfigError"]


_RUN = """
import hashlib, json, sys
import dmfftc
from dmfftc import numba_startup
numba_startup.install()  # what the dmfftc command does for its process
from dmfftc.engine import run
res = run(dmfftc.get_scenario("paper-B").with_overrides(duration=0.3))
digest = hashlib.sha256()
for a in (res.theta, res.r_e, res.command, res.J_est):
    digest.update(a.tobytes())
summary = res.to_dict()  # what the command prints, a median among it
print(json.dumps({"lean": numba_startup.installed(), "digest": digest.hexdigest(),
                  "residual_median": summary["residual_median"],
                  "scipy.linalg": "scipy.linalg" in sys.modules,
                  "matplotlib": "matplotlib" in sys.modules,
                  "unneeded": [m for m in UNNEEDED if m in sys.modules]}))
"""
#: Modules a warm run needs nothing from: numba's helpers' modules (named by the kernels'
#: environments) and ``numpy.ma`` (imported by numba's ``typeof`` and by ``np.median``).
UNNEEDED = ("numba.np.arrayobj", "numba.np.linalg", "numba.np.arraymath", "numpy.ma")
_RUN = f"UNNEEDED = {UNNEEDED!r}" + _RUN


def test_a_warm_run_loads_kernels_without_scipy_linalg_and_gives_numbas_own_results():
    """The lean cache load (no registry refresh, no scipy.linalg) = numba's own, bit for bit."""
    _python(_RUN)  # fills numba's cache if it is cold (then this process compiled)
    lean = json.loads(_python(_RUN))
    full = json.loads(_python(_RUN, **{numba_startup.ENV_OFF: "1"}))
    assert lean["lean"] is True and full["lean"] is False
    assert lean["digest"] == full["digest"]
    assert lean["residual_median"] == full["residual_median"]
    assert not lean["scipy.linalg"] and not lean["matplotlib"]
    assert lean["unneeded"] == []
    assert "numba.np.arrayobj" in full["unneeded"]  # numba's own load imports it
    assert full["scipy.linalg"]  # what numba's own start-up imports (its BLAS check)


_MODULE = """
import numpy as np
from numba import njit


@njit(cache=True)
def helper(x):
    return x * 2.0 + 1.0


@njit(cache=True)
def kernel(x):
    s = 0.0
    for v in x:
        s += helper(v) * v
    return s


@njit(cache=True)
def allocating(n):  # numba's helpers from numba.np.arrayobj, and a constant of its env
    if n < 0:
        raise ValueError("n must be at least 0")
    out = np.zeros(n)
    for i in range(n):
        out[i] = 0.5 * i
    return out
"""


def _cached_module(tmp_path: Path) -> Path:
    """A folder with a module of two cached kernels (numba caches them beside it)."""
    (tmp_path / "lazy_kernels.py").write_text(_MODULE)
    return tmp_path


def test_the_elf_symbol_table_names_the_symbols_the_bitcode_defines(tmp_path, monkeypatch):
    """What the lean load reads from the machine code = what numba reads from the module."""
    import llvmlite.binding as ll

    monkeypatch.syspath_prepend(str(_cached_module(tmp_path)))
    import lazy_kernels

    assert lazy_kernels.kernel(np.arange(4.0)) == pytest.approx(0 + 3 + 10 + 21, abs=1e-12)
    for dispatcher in (lazy_kernels.kernel, lazy_kernels.helper):
        library = next(iter(dispatcher.overloads.values())).library
        _, kind, (code, bitcode) = library.serialize_using_object_code()
        module = ll.parse_bitcode(bitcode)
        defined = {g.name for group in (module.functions, module.global_variables)
                   for g in group if not g.is_declaration}  # fmt: skip
        symbols = numba_startup.elf_defined_symbols(code)
        if sys.platform.startswith("linux"):
            assert kind == "object" and symbols == defined and len(defined) >= 2
            functions = {g.name for g in module.functions if not g.is_declaration}
            entries = numba_bitcode.elf_symbols(code) or []
            elf_functions = {n for n, k, size in entries if k == numba_bitcode.ELF_FUNCTION}
            assert elf_functions == functions  # what benchmarks/jit_profile.py maps samples to
            assert all(size > 0 for _, k, size in entries if k == numba_bitcode.ELF_FUNCTION)
        else:
            assert symbols is None  # Mach-O or COFF: numba's own load
    assert numba_startup.elf_defined_symbols(b"\x7fELF" + bytes(10)) is None  # truncated
    assert numba_startup.elf_defined_symbols(b"MZ" + bytes(100)) is None
    if sys.platform.startswith("linux"):  # a symbol table that points past the end, none
        broken = bytearray(code)
        shoff = int.from_bytes(code[0x28:0x30], "little")
        shentsize, shnum = (int.from_bytes(code[a : a + 2], "little") for a in (0x3A, 0x3C))
        for i in range(shnum):
            header = shoff + i * shentsize
            if int.from_bytes(code[header + 4 : header + 8], "little") == 2:  # SHT_SYMTAB
                broken[header + 24 : header + 32] = (len(code) + 8).to_bytes(8, "little")
                stripped = bytearray(code)
                stripped[header + 4 : header + 8] = (1).to_bytes(4, "little")  # PROGBITS
        assert numba_startup.elf_defined_symbols(bytes(broken)) is None
        assert numba_startup.elf_defined_symbols(bytes(stripped)) is None


_LINK = """
import json, sys
import numpy as np
from dmfftc import numba_startup
numba_startup.install()
from numba import njit
import lazy_kernels
x = np.linspace(-1.0, 2.0, 7)
direct = lazy_kernels.kernel(x)  # loaded from the cache
library = next(iter(lazy_kernels.kernel.overloads.values())).library
lazy = hasattr(library, "_dmfftc_bitcode") and library._shared_module is None


@njit
def caller(x):  # compiled now: links the loaded kernel's library, so parses its bitcode
    return lazy_kernels.kernel(x) + 1.0


linked = caller(x)
print(json.dumps({"lean": numba_startup.installed(), "lazy": lazy, "direct": direct,
                  "linked": linked, "parsed": library._shared_module is not None,
                  "reference": float(np.sum((2.0 * x + 1.0) * x))}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF machine code only")
def test_a_lazily_loaded_kernel_links_into_a_caller_compiled_later(tmp_path):
    folder = _cached_module(tmp_path)
    environ = {k: v for k, v in os.environ.items() if k != numba_startup.ENV_OFF}
    environ["PYTHONPATH"] = os.pathsep.join((SRC, str(folder)))
    runs = [subprocess.run([sys.executable, "-c", _LINK], capture_output=True, text=True,
                           env=environ, check=True, cwd=folder) for _ in range(2)]  # fmt: skip
    first, second = (json.loads(r.stdout) for r in runs)  # the first fills the cache
    assert second["lean"] and second["lazy"] and second["parsed"]
    assert not first["lazy"]  # compiled in that process: nothing to parse later
    for out in (first, second):
        assert out["direct"] == pytest.approx(out["reference"], rel=1e-12)
        assert out["linked"] == pytest.approx(out["direct"] + 1.0, rel=1e-12)


_ENVIRONMENT = """
import json, pickle, sys
from dmfftc import numba_startup
numba_startup.install()
import numpy as np
from numba import njit
import lazy_kernels
values = lazy_kernels.allocating(4).tolist()  # loaded from the cache in the second run
arrayobj = "numba.np.arrayobj" in sys.modules
try:
    lazy_kernels.allocating(-1)
    message = None
except ValueError as error:  # the message is a constant of the kernel's environment
    message = str(error)
pickled = [pickle.dumps(ov.environment) for ov in lazy_kernels.allocating.overloads.values()]


@njit
def fresh(n):  # compiled now: numba's compiler imports numba.np.arrayobj for it
    return np.zeros(n).sum() + lazy_kernels.allocating(n).sum()


print(json.dumps({"lean": numba_startup.installed(), "values": values, "arrayobj": arrayobj,
                  "message": message, "fresh": fresh(4),
                  "runtime_from_cache": numba_startup.runtime_from_cache(),
                  "pickled_by_numba": all(b"numba.core.environment" in p and b"dmfftc" not in p
                                          for p in pickled)}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF machine code only")
def test_a_loaded_kernel_does_not_import_numbas_helper_modules_and_keeps_its_constants(tmp_path):
    """The lazy environments: same values, same error message, pickled as numba's own."""
    folder = _cached_module(tmp_path)
    environ = {k: v for k, v in os.environ.items() if k != numba_startup.ENV_OFF}
    environ["PYTHONPATH"] = os.pathsep.join((SRC, str(folder)))
    environ["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")  # a cold cache, whatever is set
    runs = [subprocess.run([sys.executable, "-c", _ENVIRONMENT], capture_output=True,
                           text=True, env=environ, check=True, cwd=folder)
            for _ in range(2)]  # fmt: skip
    first, second = (json.loads(r.stdout) for r in runs)  # the first compiles and caches
    assert first["arrayobj"] and not second["arrayobj"]
    # numba's runtime module: compiled and written by the first, read by the second, which
    # allocates and frees arrays with it and links it into a kernel compiled there (fresh)
    (runtime,) = (tmp_path / "cache").rglob("dmfftc-runtime-*.nbo")
    assert not first["runtime_from_cache"] and second["runtime_from_cache"]
    runtime.write_bytes(b"not a pickle")  # a corrupted file: numba compiles it again
    runs.append(subprocess.run([sys.executable, "-c", _ENVIRONMENT], capture_output=True,
                               text=True, env=environ, check=True, cwd=folder))  # fmt: skip
    third = json.loads(runs[-1].stdout)
    assert not third["runtime_from_cache"] and runtime.read_bytes() != b"not a pickle"
    for out in (first, second, third):
        assert out["lean"] and out["pickled_by_numba"]
        assert out["values"] == [0.0, 0.5, 1.0, 1.5]
        assert out["message"] == "n must be at least 0"
        assert out["fresh"] == pytest.approx(3.0, abs=1e-12)


_TYPEOF = """
import json, sys
from dmfftc import numba_startup
numba_startup.install()
import numpy as np
import numba
from numba.core import errors
from numba.core.typing import typeof

base = np.arange(24.0).reshape(4, 6)
frozen = np.ones(3)
frozen.flags.writeable = False
arrays = [base, np.asfortranarray(base), base[:, ::2], base[1], frozen, np.zeros((), np.int32),
          np.zeros(2, np.complex128), np.zeros(5, bool), np.zeros((2, 3, 4), np.float32),
          np.zeros(0)]


def name(value):
    try:
        return str(numba.typeof(value))
    except errors.NumbaError as error:
        return type(error).__name__


lean = [name(a) for a in arrays] + [name(np.zeros(2, dtype=[("a", "f8"), ("b", "O")]))]
ma_after_typing = "numpy.ma" in sys.modules
reference = [str(typeof._typeof_ndarray(a, None)) for a in arrays]
subclass = [name(np.matrix(base)), str(typeof._typeof_ndarray(np.matrix(base), None))]
masked = name(np.ma.masked_array([1.0, 2.0], mask=[False, True]))
print(json.dumps({"lean": lean, "reference": reference, "ma": ma_after_typing,
                  "patched": typeof.typeof_impl.registry[np.ndarray] is not typeof._typeof_ndarray,
                  "masked": masked, "subclass": subclass}))
"""


def test_typing_an_exact_array_does_not_import_numpy_ma_and_gives_numbas_types():
    out = json.loads(_python(_TYPEOF))
    assert out["patched"] and not out["ma"]
    assert out["lean"][:-1] == out["reference"]  # numba's own function, called directly
    assert out["lean"][-1] == "NumbaValueError"  # a dtype numba cannot type, as numba says
    assert out["masked"] == "NumbaTypeError"  # still refused once numpy.ma exists
    assert out["subclass"][0] == out["subclass"][1]  # a subclass: numba's own function


_CONFIG = """
import json, sys
from pathlib import Path
from dmfftc import numba_startup
numba_startup.install()
import numba
from numba.core import config
at_import = ["yaml" in sys.modules, config.DISABLE_PERFORMANCE_WARNINGS]
Path(".numba_config.yaml").write_text("disable_performance_warnings: 1\\n")
config.reload_config()  # numba reads the file now, with yaml imported then
print(json.dumps({"at_import": at_import, "after": config.DISABLE_PERFORMANCE_WARNINGS,
                  "yaml": "yaml" in sys.modules, "lean": numba_startup.installed()}))
"""


def test_numbas_config_file_is_read_though_yaml_is_imported_only_for_it(tmp_path):
    pytest.importorskip("yaml")
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_DISABLE_PERF")}
    environ.pop(numba_startup.ENV_OFF, None)
    environ["PYTHONPATH"] = SRC

    def run(folder: Path, **extra: str) -> dict:
        folder.mkdir()
        out = subprocess.run([sys.executable, "-c", _CONFIG], capture_output=True, text=True,
                             env={**environ, **extra}, check=True, cwd=folder)  # fmt: skip
        return json.loads(out.stdout)

    lean = run(tmp_path / "lean")
    full = run(tmp_path / "full", **{numba_startup.ENV_OFF: "1"})
    assert lean["lean"] and not full["lean"]
    assert lean["at_import"] == [False, 0] and full["at_import"] == [True, 0]
    assert lean["after"] == full["after"] == 1 and lean["yaml"]
    present = tmp_path / "present"  # a file there at import: numba's own path, yaml and all
    present.mkdir()
    (present / ".numba_config.yaml").write_text("disable_performance_warnings: 1\n")
    code = "from dmfftc import numba_startup; numba_startup.install()\nimport sys, numba\n"
    code += "print(numba.core.config.DISABLE_PERFORMANCE_WARNINGS, 'yaml' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=environ, check=True, cwd=present)  # fmt: skip
    assert out.stdout.split() == ["1", "True"]


@pytest.mark.parametrize("size", [1, 2, 3, 4, 7, 10, 101, 1000])
def test_the_median_of_a_result_is_numpys(size: int):
    from dmfftc.result import median

    rng = np.random.default_rng(size)
    for values in (rng.normal(size=size), rng.integers(0, 3, size).astype(float),
                   np.abs(rng.normal(size=size)) * 1e-17, np.full(size, np.inf)):  # fmt: skip
        assert median(values) == float(np.median(values))  # the same float, not close
        with_nan = values.copy()
        with_nan[size // 2] = np.nan
        assert np.isnan(median(with_nan)) and np.isnan(np.median(with_nan))
    with np.errstate(invalid="ignore"):  # inf - inf, which np.median warns of too
        assert np.isnan(median(np.array([-np.inf, np.inf]))) and np.isnan(
            np.median(np.array([-np.inf, np.inf]))
        )
    assert np.isnan(median(np.zeros(0)))


def test_lean_loading_is_installed_when_numba_was_imported_first():
    code = "import numba\nfrom dmfftc import numba_startup as s\ns.install()\nprint(s.installed())"
    assert _python(code).strip() == "True"


def test_importing_the_library_leaves_numba_alone():
    code = "import dmfftc, numba\nfrom dmfftc import numba_startup as s\nprint(s.installed())"
    assert _python(code).strip() == "False"


def test_the_blas_check_finds_scipys_extension_without_importing_scipy_linalg():
    code = (
        "import sys, numba\nfrom dmfftc.numba_startup import _blas_file_exists\n"
        "print(_blas_file_exists(), 'scipy.linalg' in sys.modules)"
    )
    assert _python(code).split() == ["True", "False"]


def test_the_command_freezes_the_collector_after_main_and_main_does_not(monkeypatch, capsys):
    from dmfftc import cli, console

    frozen: list[bool] = []
    monkeypatch.setattr(console.gc, "freeze", lambda: frozen.append(True))
    assert cli.main(["list"]) == 0 and frozen == []
    assert console.main(["list"]) == 0 and frozen == [True, True]  # after imports, at the end
    assert console.main(["run", "no-such-scenario"]) == 2  # main's exit code, unchanged
    assert "dmfftc: error:" in capsys.readouterr().err
    assert gc.isenabled()  # back on after the imports


def test_python_m_dmfftc_is_the_command():
    environ = {k: v for k, v in os.environ.items() if k != numba_startup.ENV_OFF}
    environ["PYTHONPATH"] = SRC
    cmd = [sys.executable, "-m", "dmfftc", "run", "paper-B", "--duration", "0.05", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=environ, check=True)
    assert json.loads(out.stdout)["status"] == "ok"


def _windows_by_scan(locked: np.ndarray, N: int) -> list[tuple[int, int, int]]:
    """(joint index, first locked sample, first sample after) by a plain scan (reference)."""
    out = []
    for j in range(locked.shape[1]):
        k = 0
        while k < N:
            if not locked[k, j]:
                k += 1
                continue
            k0 = k
            while k < N and locked[k, j]:
                k += 1
            out.append((j, k0, k))
    return out


@pytest.mark.parametrize("seed", range(5))
def test_locked_motion_finds_every_window_a_plain_scan_finds(seed: int):
    """The vectorised window search of ``Result.locked_motion`` against a sample-by-sample scan
    (locks from the first sample, to the last, single samples, random runs)."""
    from dmfftc.result import Result

    rng = np.random.default_rng(seed)
    N, n = 200, 4
    locked = rng.random((N + 1, n)) < 0.5
    locked[:, 0] = True  # locked throughout
    locked[:, 1] = False  # never
    locked[::7, 2] = True  # isolated samples, the first one included
    theta = rng.standard_normal((N + 1, n))
    res = Result.__new__(Result)  # only the fields locked_motion reads
    object.__setattr__(res, "t", np.arange(N + 1) * 0.01)
    object.__setattr__(res, "theta", theta)
    object.__setattr__(res, "locked", locked)
    expected = [
        {"joint": j + 1, "start_s": float(res.t[k0]), "end_s": float(res.t[k]),
         "max_motion_rad": float(np.max(np.abs(theta[k0 : k + 1, j] - theta[k0, j])))}
        for j, k0, k in _windows_by_scan(locked, N)
    ]  # fmt: skip
    assert res.locked_motion() == expected
    assert any(w["joint"] == 1 and w["start_s"] == 0.0 and w["end_s"] == 2.0 for w in expected)
