"""KLU (SuiteSparse's sparse LU for circuit matrices), the solver ANDES uses through kvxopt.

One :class:`KLUPattern` per compressed-sparse-column (CSC) pattern holds the symbolic analysis
(BTF + AMD ordering), done once; :meth:`KLUPattern.factor` makes a numeric factorisation for
each matrix of that pattern, :meth:`KLUPattern.refactor` redoes one in place for new values
with the same pivots (no pivot search: about a third of the time), and
:meth:`KLUPattern.solve` solves with it. Used by the sparse integrator path (simcore.linsolve),
the power flow (simcore.powerflow.jacobian) and the dense state matrix of the small-signal
analysis (simcore.eigs_sparse, :func:`solve_columns`); all fall back to SuperLU (scipy) where
kvxopt does not import (:func:`available`).

For the power flow (``KLUPattern(..., refactorable=True)``) the KLU library kvxopt ships
(``kvxopt.libs/libklu-*``) is called directly through :mod:`ctypes` (:class:`_Symbolic`,
:class:`_Numeric`): no kvxopt matrices are built and the refactorisation is available. The
integrator and the state matrix keep the kvxopt binding (its solves are cheaper in a loop),
and so does everything where that library cannot be loaded (same library and defaults, so the
same factors; :meth:`KLUPattern.refactor` then factors afresh).
"""

from __future__ import annotations

import ctypes
import glob
import os
import weakref

import numpy as np

try:
    from kvxopt import klu as _klu
    from kvxopt import matrix as _matrix
    from kvxopt import spmatrix as _spmatrix
except ImportError:  # pragma: no cover - kvxopt is a dependency; exercised by a forced test
    _klu = None

RCOND_DROP = 1e-3
"""A refactorisation is refused (and the matrix factored afresh, with pivoting) where KLU's
pivot ratio ``min |U_kk| / max |U_kk|`` falls below this fraction of the one of the
factorisation whose pivots it reuses, or where its reciprocal pivot growth falls below it."""


def available() -> bool:
    """Whether the kvxopt binding imports."""
    return _klu is not None


class KLUPattern:
    """The symbolic analysis of one square CSC pattern (``indices``, ``indptr``: sorted rows
    per column, no duplicates), and a right-hand-side buffer shared by its solves."""

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int, *,
                 refactorable: bool = False):
        """``refactorable``: through the library directly (:meth:`refactor` reuses pivots, no
        kvxopt matrix is built: the power flow, a few solves per pattern); else through the
        kvxopt binding, whose solves measured a few per cent cheaper in the integrator's
        loop of thousands per factorisation (ACTIVSg2000, docs/model.md)."""
        if _klu is None:
            raise RuntimeError("KLU needs kvxopt, which does not import")
        self.n = n
        self._rhs_view = np.zeros(n)
        direct = refactorable and _LIB is not None
        self._c = _Symbolic.analyze(indices, indptr, n) if direct else None
        if self._c is not None:
            return
        cols = np.repeat(np.arange(n), np.diff(indptr))
        self._K = _spmatrix(1.0, np.asarray(indices).tolist(), cols.tolist(), (n, n))
        self._symbolic = _klu.symbolic(self._K)
        self._rhs = _matrix(0.0, (n, 1))
        self._rhs_view = np.asarray(self._rhs).reshape(n)  # shares kvxopt's buffer

    def factor(self, values: np.ndarray) -> object | None:
        """Numeric factors of the matrix with CSC ``values (nnz,)``; None where it is singular
        or not finite."""
        if not np.all(np.isfinite(values)):
            return None
        if self._c is not None:
            return self._c.factor(values)
        self._K.V = _matrix(np.ascontiguousarray(values, dtype=float))
        try:
            return _klu.numeric(self._K, self._symbolic)
        except ArithmeticError:  # singular
            return None

    def refactor(self, numeric: object, values: np.ndarray) -> object | None:
        """Factors of the matrix with ``values``, reusing (and overwriting) ``numeric``'s
        pivots where that stays accurate (see ``RCOND_DROP``), else a fresh :meth:`factor`;
        None where it is singular or not finite. ``numeric`` must not be used afterwards."""
        if not np.all(np.isfinite(values)):
            return None
        if self._c is not None and isinstance(numeric, _Numeric) \
                and numeric.refactor(values, RCOND_DROP):
            return numeric
        return self.factor(values)

    def solve_many(self, numeric: object, rhs: np.ndarray) -> np.ndarray:
        """``A^-1 rhs`` for ``rhs (n, m)``: every column in one call (KLU solves them four at
        a time)."""
        if self._c is not None:
            return self._c.solve(numeric, np.array(rhs, dtype=float, order="F"))
        B = _matrix(np.asfortranarray(rhs, dtype=float))
        _klu.solve(self._K, self._symbolic, numeric, B)
        return np.asarray(B)

    def solve(self, numeric: object, rhs: np.ndarray, out: np.ndarray | None = None
              ) -> np.ndarray:
        """``A^-1 rhs`` with the factors ``numeric`` of ``A``, into ``out`` (a new array when
        None)."""
        self._rhs_view[:] = rhs
        if self._c is not None:
            self._c.solve(numeric, self._rhs_view)
        else:
            _klu.solve(self._K, self._symbolic, numeric, self._rhs)
        if out is None:
            return self._rhs_view.copy()
        out[...] = self._rhs_view
        return out


def solve_columns(A, rhs: np.ndarray) -> np.ndarray | None:
    """``A^-1 rhs`` for a square scipy sparse ``A`` and a dense ``rhs (n, m)`` (one KLU
    factorisation, every column in one call); None where ``A`` is singular."""
    A = A.tocsc(copy=True)
    A.sum_duplicates()
    A.sort_indices()
    pattern = KLUPattern(A.indices, A.indptr, A.shape[0])
    numeric = pattern.factor(A.data)
    return None if numeric is None else pattern.solve_many(numeric, rhs)


# ---------------------------------------------------------------------------- ctypes binding
# KLU's C interface (klu.h, int version): klu_common holds the options and the status.

KLU_OK = 0


class _Common(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("tol", "memgrow", "initmem_amd", "initmem", "maxwork")] + \
        [(name, ctypes.c_int) for name in ("btf", "ordering", "scale")] + \
        [("user_order", ctypes.c_void_p), ("user_data", ctypes.c_void_p)] + \
        [(name, ctypes.c_int) for name in
         ("halt_if_singular", "status", "nrealloc", "structural_rank", "numerical_rank",
          "singular_col", "noffdiag")] + \
        [(name, ctypes.c_double) for name in ("flops", "rcond", "condest", "rgrowth", "work")] + \
        [("memusage", ctypes.c_size_t), ("mempeak", ctypes.c_size_t),
         ("_spare", ctypes.c_char * 256)]  # room should a build add fields


def _load() -> ctypes.CDLL | None:
    """kvxopt's own libklu with its prototypes, or None where it is not found or its options
    do not read as KLU's documented defaults (another struct layout)."""
    if _klu is None:
        return None
    libs = os.path.join(os.path.dirname(os.path.dirname(_klu.__file__)), "kvxopt.libs")
    found = sorted(glob.glob(os.path.join(libs, "libklu*.so*")))
    if not found:
        return None
    try:
        lib = ctypes.CDLL(found[0])
    except OSError:
        return None
    p, common = ctypes.c_void_p, ctypes.POINTER(_Common)
    ints = np.ctypeslib.ndpointer(np.int32, flags="C_CONTIGUOUS")
    reals = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
    fortran = np.ctypeslib.ndpointer(np.float64, flags="F_CONTIGUOUS")
    for name, args, res in (
        ("klu_defaults", [common], ctypes.c_int),
        ("klu_analyze", [ctypes.c_int, ints, ints, common], p),
        ("klu_factor", [ints, ints, reals, p, common], p),
        ("klu_refactor", [ints, ints, reals, p, p, common], ctypes.c_int),
        ("klu_rcond", [p, p, common], ctypes.c_int),
        ("klu_rgrowth", [ints, ints, reals, p, p, common], ctypes.c_int),
        ("klu_solve", [p, p, ctypes.c_int, ctypes.c_int, fortran, common], ctypes.c_int),
        ("klu_free_symbolic", [ctypes.POINTER(p), common], ctypes.c_int),
        ("klu_free_numeric", [ctypes.POINTER(p), common], ctypes.c_int),
    ):
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    probe = _Common()
    lib.klu_defaults(ctypes.byref(probe))
    if (probe.tol, probe.btf, probe.ordering, probe.scale, probe.halt_if_singular) != \
            (0.001, 1, 0, 2, 1):
        return None
    return lib


_LIB = _load()


def _free(fn_name: str, ptr: ctypes.c_void_p, common: _Common) -> None:
    if ptr.value and _LIB is not None:
        getattr(_LIB, fn_name)(ctypes.byref(ptr), ctypes.byref(common))


class _Symbolic:
    """klu_analyze of one pattern (freed with the object)."""

    def __init__(self, ptr: ctypes.c_void_p, indices: np.ndarray, indptr: np.ndarray,
                 n: int, common: _Common):
        self.ptr, self.indices, self.indptr, self.n, self.common = ptr, indices, indptr, n, common
        weakref.finalize(self, _free, "klu_free_symbolic", ptr, common)

    @classmethod
    def analyze(cls, indices: np.ndarray, indptr: np.ndarray, n: int) -> _Symbolic | None:
        """None where KLU cannot analyse the pattern (then the kvxopt binding is used)."""
        common = _Common()
        _LIB.klu_defaults(ctypes.byref(common))
        ai = np.ascontiguousarray(indices, dtype=np.int32)
        ap = np.ascontiguousarray(indptr, dtype=np.int32)
        ptr = ctypes.c_void_p(_LIB.klu_analyze(n, ap, ai, ctypes.byref(common)))
        if not ptr.value:
            return None
        return cls(ptr, ai, ap, n, common)

    def factor(self, values: np.ndarray) -> _Numeric | None:
        x = np.ascontiguousarray(values, dtype=float)
        common = self.common
        ptr = ctypes.c_void_p(_LIB.klu_factor(self.indptr, self.indices, x, self.ptr,
                                              ctypes.byref(common)))
        numeric = _Numeric(self, ptr) if ptr.value else None
        if numeric is None or common.status != KLU_OK:
            return None  # singular (freed with the object)
        numeric.rcond0 = numeric.rcond()
        return numeric

    def solve(self, numeric: _Numeric, b: np.ndarray) -> np.ndarray:
        """``b`` (``(n,)`` or Fortran-ordered ``(n, m)``) overwritten by ``A^-1 b``."""
        nrhs = 1 if b.ndim == 1 else b.shape[1]
        view = b.reshape(self.n, nrhs, order="F")
        _LIB.klu_solve(self.ptr, numeric.ptr, self.n, nrhs, view, ctypes.byref(self.common))
        return b


class _Numeric:
    """klu_factor's factors of one matrix (freed with the object; keeps its pattern alive)."""

    def __init__(self, symbolic: _Symbolic, ptr: ctypes.c_void_p):
        self.symbolic, self.ptr, self.rcond0 = symbolic, ptr, 0.0
        weakref.finalize(self, _free, "klu_free_numeric", ptr, symbolic.common)

    def rcond(self) -> float:
        """KLU's cheap pivot ratio ``min |U_kk| / max |U_kk|`` (O(n))."""
        common = self.symbolic.common
        _LIB.klu_rcond(self.symbolic.ptr, self.ptr, ctypes.byref(common))
        return float(common.rcond)

    def refactor(self, values: np.ndarray, drop: float) -> bool:
        """New values, same pivots, in place; False where KLU fails, where the pivot ratio
        falls below ``drop`` times the one of the factorisation that chose the pivots, or
        where the reciprocal pivot growth ``min_j max |A_.j| / max |U_.j|`` (scaled, 1 at
        best) falls below ``drop`` (the factors are then not to be used)."""
        sym, common = self.symbolic, self.symbolic.common
        x = np.ascontiguousarray(values, dtype=float)
        ok = _LIB.klu_refactor(sym.indptr, sym.indices, x, sym.ptr, self.ptr,
                               ctypes.byref(common))
        if not ok or common.status != KLU_OK or self.rcond() < drop * self.rcond0:
            return False
        _LIB.klu_rgrowth(sym.indptr, sym.indices, x, sym.ptr, self.ptr, ctypes.byref(common))
        return common.status == KLU_OK and common.rgrowth >= drop
