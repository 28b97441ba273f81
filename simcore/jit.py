"""The numba decorator every compiled model kernel uses (one place for the flags).

Model equations (simcore.models.*, the network in simcore.dae) are written once as ``@njit``
functions over one realisation; the batched numpy path loops over the batch inside compiled
code and the compiled Newton kernel (simcore.compiled) calls the same functions. Without numba
the decorator returns the plain Python function: the same arithmetic, much slower.
"""

from __future__ import annotations

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; plain Python still works
    numba = None

# reassociation lets the dot products vectorise; NaN/inf semantics stay (no "fast" flags)
FASTMATH = {"reassoc", "contract", "arcp"}


def available() -> bool:
    """Whether numba is installed (the kernels are compiled)."""
    return numba is not None


def njit(fn):
    """``numba.njit`` with the project's flags (cached, no GIL, FASTMATH), or ``fn`` as is."""
    return numba.njit(cache=True, nogil=True, fastmath=FASTMATH)(fn) if numba is not None else fn
