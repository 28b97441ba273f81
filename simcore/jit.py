"""The numba decorator every compiled model kernel uses (one place for the flags).

Model equations (simcore.models.*, the network in simcore.dae) are written once as ``@njit``
functions over one realisation; the batched numpy path loops over the batch inside compiled
code and the compiled Newton kernel (simcore.compiled) calls the same functions. Without numba
the decorator returns the plain Python function: the same arithmetic, much slower.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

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


def njit_exact(fn):
    """``numba.njit`` without fast-math (cached, no GIL): every operation is the IEEE one numpy
    performs, for kernels that must give numpy's results bit for bit (decisions, sums in a
    fixed order); ``fn`` as is without numba."""
    return numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn


def kernel(fn):
    """:func:`njit` for a model's per-realisation kernel: also inlined into its callers (numba
    IR), so the compiled Newton loop pays no call or reference-count overhead per model.
    Callers pass its arguments one by one (numba does not inline ``f(*args)``)."""
    if numba is None:
        return fn
    return numba.njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")(fn)


def drop_stale_cache(module_file: str, *deps: str) -> None:
    """Numba keys a module's on-disk cache on that module's own file: a kernel that calls
    (and inlines) kernels of other modules would keep their old code after they change. Call
    this at the top of such a module, before its ``@njit`` functions, with the files of the
    modules whose kernels it calls: when their content changed since the cache was written,
    the module's cache files (``__pycache__/<module>.*.nbi|nbc``) are removed (numba then
    compiles afresh and writes them again)."""
    if numba is None:
        return
    src = Path(module_file)
    cache = src.parent / "__pycache__"
    digest = hashlib.sha256(b"".join(Path(d).read_bytes() for d in deps)).hexdigest()
    stamp = cache / f"{src.stem}.deps"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for old in (*cache.glob(f"{src.stem}.*.nbi"), *cache.glob(f"{src.stem}.*.nbc")):
            old.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install keeps whatever cache it shipped with
        pass
