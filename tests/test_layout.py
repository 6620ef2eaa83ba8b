"""The package's layout rules, read from the source (no import, no run).

A private name (``_name``) is a module's own business: another package of ``dmfftc`` (a
sub-package such as ``dmfftc.runtime``, or the top level for a sub-package) and the scripts
beside the package (``benchmarks/``, ``examples/``) do not import one. Modules of one
package may share private helpers. What is checked is ``from dmfftc… import _name``; a
private attribute reached through an object (``est._theta``) is not seen.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _private_imports(path: Path) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from dmfftc… import _name`` in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dmfftc"):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append((node.module, alias.name))
    return found


def _package(path: Path, src: Path = SRC) -> str:
    """The package a module under ``src`` belongs to (``dmfftc.runtime`` for its modules)."""
    return ".".join(path.relative_to(src).parts[:-1])


def _crossing(path: Path, src: Path = SRC) -> list[str]:
    """The private imports of ``path`` (under ``src``) from a module of another package."""
    return [
        f"{m}.{n}" for m, n in _private_imports(path) if m.rsplit(".", 1)[0] != _package(path, src)
    ]


def _offenders() -> list[str]:
    bad = []
    for path in sorted((SRC / "dmfftc").rglob("*.py")):
        bad += [f"{path.relative_to(ROOT)}: {name}" for name in _crossing(path)]
    for folder in ("benchmarks", "examples"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            bad += [f"{path.relative_to(ROOT)}: {m}.{n}" for m, n in _private_imports(path)]
    return bad


def test_no_private_name_is_imported_across_a_package_or_from_outside_it():
    assert _offenders() == []


def test_the_scan_sees_a_private_import_across_packages(tmp_path: Path):
    """The scan itself: a module of ``dmfftc.runtime`` importing a private name of the top
    level is found, one importing a private name of its own package is not."""
    bad = tmp_path / "src" / "dmfftc" / "runtime" / "probe.py"
    bad.parent.mkdir(parents=True)
    bad.write_text(
        "from dmfftc.engine_glue import _hidden\nfrom dmfftc.runtime.guard import _ours\n",
        encoding="utf-8",
    )
    assert _private_imports(bad) == [
        ("dmfftc.engine_glue", "_hidden"),
        ("dmfftc.runtime.guard", "_ours"),
    ]
    assert _crossing(bad, tmp_path / "src") == ["dmfftc.engine_glue._hidden"]
