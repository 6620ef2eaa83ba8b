"""The ``dmfftc`` command as a whole process: :func:`dmfftc.cli.main` with a cheaper start and exit.

This is the console script and ``python -m dmfftc``; in-process callers (tests, notebooks)
call :func:`dmfftc.cli.main`, which leaves the garbage collector alone. Two things differ
here, none about what the command does: numba loads its cached kernels the lean way
(:mod:`dmfftc.numba_startup`; a library's import does not patch numba in its user's
process, the command's process is its own), and two things about Python's cyclic garbage
collector:

* while the command's modules are imported (numba, numpy, pydantic, the package: a few
  hundred thousand objects, no garbage) the collector is off, and those objects are then
  frozen (``gc.freeze``: kept out of every later pass; they live until the exit anyway):
  each pass would walk all of them again, 0.07 s in all of a ``dmfftc run``. The
  collector runs as usual on what the command creates after that;
* after the command, before the interpreter exits, it is frozen (``gc.freeze``): the exit's
  last collection would walk every object of the process (numba's type system and LLVM
  handles among them), about 0.15 s of a 0.6 s ``dmfftc run``, to free what the process is
  about to give back anyway. Outputs are complete by then (files are closed where they are
  written; the interpreter flushes the standard streams), and objects are still freed when
  their last reference goes.
"""

from __future__ import annotations

import gc
from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``dmfftc`` command (``argv`` as :func:`dmfftc.cli.main` takes it); its exit code."""
    from dmfftc import numba_startup

    numba_startup.install()  # this process is the command's own (a library user opts in)
    collecting = gc.isenabled()
    gc.disable()
    try:
        from dmfftc.cli import main as cli_main

        gc.freeze()
    finally:
        if collecting:
            gc.enable()
    code = cli_main(argv)
    gc.freeze()
    return code
