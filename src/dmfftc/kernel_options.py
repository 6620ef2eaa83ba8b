"""numba options of the package's leaf kernels (the compiled functions that allocate nothing).

``@njit(**LEAF)`` compiles a function with numba's cache and without its reference-counting
runtime (NRT): a call then no longer increments and decrements the count of every array it
is handed (atomic operations, about 10 ns per array per call, measured: 118 against 49 ns for
a 4×6 dual-point evaluation called from a compiled loop). The arithmetic is unchanged (the
results are the same bits). Such a function must not allocate (no ``np.empty``, no copy by
slice assignment ``a[:] = b``, no array returned); numba refuses to compile it otherwise
("NRT required but not enabled"). Views, scalars and tuples are fine.

Only a kernel whose callees are LEAF kernels themselves, or :data:`SELF_CONTAINED` ones, may
be one: numba compiles a callee that does not set ``_nrt`` with its caller's setting, so an
allocating callee first compiled from a LEAF caller (a cold cache) fails.
``@njit(**SELF_CONTAINED)`` sets the runtime explicitly, so such a callee is compiled with it
whatever its caller: it may use what needs the runtime (``np.dot`` with an ``out`` array, as
:func:`dmfftc.estimator.revolute.revolute_predict` does for ``F P Fᵀ``) and allocate
temporaries, as long as it frees them before it returns (it returns no new array and keeps
none; ``tests/test_kernel_options.py`` counts the runtime's allocations and frees across
such calls). The engine's step loop (:func:`dmfftc.engine_kernel._episode_kernel`) keeps the
runtime: it allocates its scratch, and the detector's settling allocates.
"""

from __future__ import annotations

from typing import Any

__all__ = ["LEAF", "SELF_CONTAINED"]

#: ``njit`` keyword arguments of a leaf kernel (``_nrt`` is numba's flag for the runtime).
LEAF: dict[str, Any] = {"cache": True, "_nrt": False}

#: ``njit`` keyword arguments of a kernel that allocates and frees its own temporaries and may
#: be called from a leaf kernel (the runtime set explicitly: see the module docstring).
SELF_CONTAINED: dict[str, Any] = {"cache": True, "_nrt": True}
