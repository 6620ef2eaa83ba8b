"""numba options of the package's leaf kernels (the compiled functions that allocate nothing).

``@njit(**LEAF)`` compiles a function with numba's cache and without its reference-counting
runtime (NRT): a call then no longer increments and decrements the count of every array it
is handed (atomic operations, about 10 ns per array per call, measured: 118 against 49 ns for
a 4×6 dual-point evaluation called from a compiled loop). The arithmetic is unchanged (the
results are the same bits). Such a function must not allocate (no ``np.empty``, no copy by
slice assignment ``a[:] = b``, no array returned); numba refuses to compile it otherwise
("NRT required but not enabled"). Views, scalars and tuples are fine.

Only a kernel whose callees are all LEAF kernels themselves may be one: numba compiles a
callee that does not set ``_nrt`` with its caller's setting, so an allocating callee first
compiled from a LEAF caller (a cold cache) fails. The engine's step loop
(:func:`dmfftc.engine_kernel._episode_kernel`) therefore keeps the runtime: it allocates, and
it calls the fused estimator's kernels, which do.
"""

from __future__ import annotations

from typing import Any

__all__ = ["LEAF"]

#: ``njit`` keyword arguments of a leaf kernel (``_nrt`` is numba's flag for the runtime).
LEAF: dict[str, Any] = {"cache": True, "_nrt": False}
