"""Compiled loops: the one place orthopost meets numba.

Most of orthopost is numpy over whole arrays. A few stages are recurrences (the time law's
forward and backward passes with speed-dependent acceleration bounds, the G-code fast path's
modal state, the joint program's point selection), where numpy needs many passes over the data
and a compiled loop needs one (DESIGN.md §3: "a compiled loop is the alternative if it is
cleaner"). Those loops are written in plain Python over arrays and compiled by numba.

Rules for a kernel:

- It lives in a private module of its stage (``_*_kernels.py`` or similar) and is decorated
  with :func:`kernel`. The stage imports that module **inside the function that uses it**, so
  that ``import orthopost`` and ``orthopost --help`` never import numba (about 0.3 s).
- It takes and returns numpy arrays and scalars only, does no I/O and allocates its outputs
  up front; its docstring gives units and shapes like any other numeric function.
- Compiled code is cached on disk next to the module (numba's ``__pycache__``; where that is
  not writable, numba's per-user cache), so only a process on a new install or after an upgrade
  pays the compile time, about 0.5-2 s per module.
- Floating point follows IEEE 754 as numpy does (no ``fastmath``) and division by zero gives
  inf or NaN as in numpy (``error_model="numpy"``): a kernel and the same expression in numpy
  agree, and the same input gives the same bits on every run.
- A kernel calls only kernels of its own module. numba's cache checks the caller's source
  file alone, so after an edit to another module's kernel a cross-module call could run the
  old machine code. That is why the few scalar helpers (NaN-aware min and max, named after
  their numpy twins: ``maximum``/``minimum`` propagate NaN, ``fmax``/``fmin`` skip it) are
  repeated in each kernel module instead of shared.
- It releases the GIL (``nogil``), so a stage may run kernels on both cores from threads.
  ``parallel=True`` (``numba.prange``) uses numba's own thread pool, sized by
  :func:`set_threads` (batch workers use one thread each).
- No BLAS in a kernel (``np.dot``, ``@``, ``np.linalg``): numba takes BLAS from
  ``scipy.linalg``, whose import (~0.16 s) orthopost keeps out of numba's start-up
  (:func:`_numba`); the stages' small products are written out (3x3) or left to numpy.
"""
from __future__ import annotations

import sys
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

#: numba options every kernel shares (see the module docstring for why).
OPTIONS = dict(nogil=True, cache=True, fastmath=False,
               error_model="numpy", boundscheck=False)


def kernel(fn: F | None = None, *, parallel: bool = False):
    """Compile ``fn`` with numba under orthopost's shared options.

    Use as ``@kernel`` or ``@kernel(parallel=True)``. The returned dispatcher compiles on its
    first call (or loads the cached machine code) and keeps ``.py_func``, the plain Python
    function, for debugging.
    """
    numba = _numba()

    def wrap(f: F) -> F:
        return numba.njit(parallel=parallel, **OPTIONS)(f)

    return wrap if fn is None else wrap(fn)


_READY = False


def _numba():
    """``numba``, its array support loaded without ``scipy.linalg``.

    numba's ``numba.np.arraymath`` probes for BLAS by importing ``scipy.linalg.cython_blas``
    when it is first loaded (the first kernel to compile or load from the cache): the
    import of ``scipy.linalg`` was ~0.16 s of a command's start-up.  No kernel uses BLAS
    (module docstring), so the probe is made to find none (a ``None`` entry in
    ``sys.modules`` fails that one import at once), unless ``scipy.linalg`` is loaded
    already (then the probe costs nothing and numba keeps its BLAS).
    """
    global _READY
    import numba

    if not _READY:
        _READY = True
        probe = "scipy.linalg.cython_blas"
        if "scipy.linalg" not in sys.modules and probe not in sys.modules:
            sys.modules[probe] = None
            try:
                import numba.np.arraymath  # noqa: F401 - numba's own, loaded once
            finally:
                if sys.modules.get(probe, 0) is None:
                    del sys.modules[probe]
    return numba


def set_threads(n: int) -> None:
    """Use at most ``n`` threads in ``parallel=True`` kernels of this process (n >= 1)."""
    import numba

    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
