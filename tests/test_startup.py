"""Start-up: ``import dmfftc`` stays light, public names load on use, numba's lean cache loads.

No timing is asserted (timings live in ``benchmarks/startup.py``): these tests check what a
process imports and that the lean cache loading gives the very results of numba's own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import dmfftc
from dmfftc import numba_startup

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
from dmfftc.engine import run
res = run(dmfftc.get_scenario("paper-B").with_overrides(duration=0.3))
digest = hashlib.sha256()
for a in (res.theta, res.r_e, res.command, res.J_est):
    digest.update(a.tobytes())
print(json.dumps({"lean": numba_startup.installed(), "digest": digest.hexdigest(),
                  "scipy.linalg": "scipy.linalg" in sys.modules,
                  "matplotlib": "matplotlib" in sys.modules}))
"""


def test_a_warm_run_loads_kernels_without_scipy_linalg_and_gives_numbas_own_results():
    """The lean cache load (no registry refresh, no scipy.linalg) = numba's own, bit for bit."""
    _python(_RUN)  # fills numba's cache if it is cold (then this process compiled)
    lean = json.loads(_python(_RUN))
    full = json.loads(_python(_RUN, **{numba_startup.ENV_OFF: "1"}))
    assert lean["lean"] is True and full["lean"] is False
    assert lean["digest"] == full["digest"]
    assert not lean["scipy.linalg"] and not lean["matplotlib"]
    assert full["scipy.linalg"]  # what numba's own start-up imports (its BLAS check)


def test_lean_loading_is_installed_when_numba_was_imported_first():
    code = "import numba, dmfftc\nfrom dmfftc import numba_startup as s\nprint(s.installed())"
    assert _python(code).strip() == "True"


def test_the_blas_check_finds_scipys_extension_without_importing_scipy_linalg():
    code = (
        "import sys, numba\nfrom dmfftc.numba_startup import _blas_file_exists\n"
        "print(_blas_file_exists(), 'scipy.linalg' in sys.modules)"
    )
    assert _python(code).split() == ["True", "False"]
