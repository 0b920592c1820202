"""Sparse symmetric positive definite solves with one symbolic analysis per flow.

Every flow step solves ``A_k x = b`` where ``A_k`` keeps one sparsity pattern for the whole flow.
A :class:`SPDSolver` is built once per pattern (fill-reducing ordering and symbolic analysis) and
then refactorised numerically for each step. Backends, chosen by measurement (``bench/README.md``):

``pardiso``
    Intel MKL PARDISO through ``pypardiso`` (x86-64 wheels): analysis once (phase 11), numeric
    Cholesky per step (22), solve (33); the fastest (bench/README.md, "Solver choice").
``qdldl``
    The QDLDL LDL^T solver (wheels everywhere): AMD ordering once, ``update`` per step.
``superlu``
    SciPy's SuperLU, refactorised from scratch each time: the always-available fallback.

The default is the first that imports; ``SHAPESPECTRA_SOLVER`` overrides it.

A factorisation that fails is tried again with the next backend of :data:`BACKENDS` not yet
tried that imports (PARDISO's Cholesky gives up on nearly singular rows that an LDL^T or an LU still
factors: a tiny component that a flow has all but collapsed); the solver goes on with the
backend that succeeded and says so in :attr:`SPDSolver.history`. PARDISO's improved two-level
factorisation (``iparm(24) = 10``, 9 % off m1 on 50k vertices) refuses no pivot: its factor then
holds NaN, which the first solve finds, and the same matrix goes to the next backend there. Only
when every one fails is the matrix :class:`NotPositiveDefinite`.
"""

from __future__ import annotations

import functools
import glob
import os
import sys
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from .errors import FlowError, ParameterError
from .guards import UnboundedSolution

BACKENDS = ("pardiso", "qdldl", "superlu")


class NotPositiveDefinite(FlowError, ArithmeticError):
    """Every backend found the matrix singular or indefinite."""


PARDISO_IPARM = {
    1: 1,  # use the values below, not MKL's defaults
    2: 3,  # nested dissection, METIS's parallel version (bench/README.md, "Robustness corpus")
    24: 10,  # the improved two-level parallel factorisation (bench/README.md, "Robustness corpus")
    25: 2,  # the parallel forward and backward solve (bench/README.md, "Robustness corpus")
}
"""PARDISO's ``iparm`` settings (1-based, as MKL's documentation numbers them) for every solver."""

MKL_PLACES = ("lib", "lib64", "Library/bin")
"""Where the mkl wheel puts libmkl_rt, under the environment's prefix."""


@functools.cache
def _pardiso_available() -> bool:
    # pypardiso asks ctypes for libmkl_rt (an ldconfig and a compiler run), then searches the
    # whole environment for it, on every construction: half a second of a cold start. The mkl
    # wheel puts it in the prefix's lib folder; pointed at it, pypardiso loads it at once.
    if "PYPARDISO_MKL_RT" not in os.environ:
        for place in MKL_PLACES:
            found = sorted(glob.glob(os.path.join(sys.prefix, place, "*mkl_rt*")), key=len)
            if found:
                os.environ["PYPARDISO_MKL_RT"] = found[0]
                break
    try:
        import pypardiso

        solver = pypardiso.PyPardisoSolver()
    except Exception:
        return False
    os.environ.setdefault("PYPARDISO_MKL_RT", solver.libmkl._name)  # (found by its own search)
    return True


def _qdldl_available() -> bool:
    try:
        import qdldl  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _fastest_available() -> str:
    if _pardiso_available():
        return "pardiso"
    if _qdldl_available():
        return "qdldl"
    return "superlu"


def available(backend: str) -> bool:
    """Whether a backend of :data:`BACKENDS` imports here (SuperLU always does)."""
    return {"pardiso": _pardiso_available, "qdldl": _qdldl_available}.get(backend, lambda: True)()


def default_backend() -> str:
    """The solver backend used when none is given (``SHAPESPECTRA_SOLVER`` or the fastest)."""
    chosen = os.environ.get("SHAPESPECTRA_SOLVER")
    if chosen:
        if chosen not in BACKENDS:
            raise ParameterError("SHAPESPECTRA_SOLVER", f"must be one of {BACKENDS}, got {chosen!r}")
        return chosen
    return _fastest_available()


@functools.cache
def _openblas_pools():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController().select(internal_api="openblas")


def single_threaded_openblas():
    """Context manager: NumPy's OpenBLAS on one thread while a flow runs.

    Its idle threads, woken by the small BLAS calls between steps, spin and take the cores from
    the sparse factorisation (bench/README.md, "Solver choice"). The flow's own NumPy work is
    memory-bound and loses nothing.
    """
    return _openblas_pools().limit(limits=1)


class SPDSolver:
    """Factorise and solve ``A x = B`` for SPD matrices of one fixed pattern.

    Parameters
    ----------
    indptr, indices : CSR arrays of the upper triangle (diagonal included), ``(n+1,)`` and ``(nnz,)``
    n : matrix size
    backend : one of :data:`BACKENDS`, default :func:`default_backend`
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n: int, backend: str | None = None):
        self.backend = backend or default_backend()
        if self.backend not in BACKENDS:
            raise ParameterError("solver", f"must be one of {BACKENDS}, got {self.backend!r}")
        self.n = n
        self._indptr = indptr
        self._indices = indices
        self._impl = None
        self._upper = None
        self.factorizations = 0
        self.history: list[str] = [self.backend]
        """The backends used, in order, each change with the factorisation it happened at and why."""

    @property
    def description(self) -> str:
        """The backend, and every change of it, in words (``"pardiso"``, ``"pardiso, then qdldl ..."``)."""
        return ", then ".join(self.history)

    def factor(self, data: np.ndarray) -> None:
        """Numeric factorisation of the matrix with upper-triangle values ``data`` ``(nnz,)``.

        A backend that fails hands over to the next one of :data:`BACKENDS` (see the module
        docstring); raises :class:`NotPositiveDefinite` when none can factor it.
        """
        if not np.all(np.isfinite(data)):
            raise NotPositiveDefinite("matrix has non-finite entries")
        self.factorizations += 1
        self._factor_or_hand_over(data)

    def _factor_or_hand_over(self, data: np.ndarray) -> None:
        while True:
            try:
                self._factor_with_backend(data)
                return
            except NotPositiveDefinite as exc:
                self._hand_over(str(exc))

    def _hand_over(self, reason: str, error: type[Exception] = NotPositiveDefinite) -> None:
        """Go on with the next backend not yet tried that imports; raises ``error`` when there is
        none."""
        tried = {entry.split(" ")[0] for entry in self.history}
        untried = [b for b in BACKENDS if b not in tried and available(b)]
        if not untried:
            raise error(f"{self.description}: {reason}") from None
        self.close()
        self.backend = untried[0]
        self.history.append(f"{self.backend} from factorisation {self.factorizations} ({reason})")

    def _factor_with_backend(self, data: np.ndarray) -> None:
        upper = sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))
        if self.backend == "pardiso":
            self._factor_pardiso(upper)
        elif self.backend == "qdldl":
            self._factor_qdldl(upper.tocsc())
        else:
            import scipy.sparse.linalg as spla

            full = (upper + sp.triu(upper, 1).T).tocsc()
            try:
                self._impl = spla.splu(full)
            except RuntimeError as exc:
                raise NotPositiveDefinite(str(exc)) from exc
        self._upper = upper

    def solve(self, B: np.ndarray, accept: Callable[[np.ndarray], str | None] | None = None) -> np.ndarray:
        """Solve for every column of ``B`` ``(n, C)`` with the current factor; returns ``(n, C)``.

        A solution that is not finite, or that ``accept(X)`` gives a reason against (a bound the
        caller knows: :class:`~shapespectra.guards.PartBounds`), is a failed solve: the same matrix
        goes to the next backend, as a failed factorisation does. Raises
        :class:`NotPositiveDefinite` (not finite) or :class:`~shapespectra.guards.UnboundedSolution`
        (refused) when no backend is left.
        """
        B = np.asarray(B, dtype=np.float64)
        while True:
            X = self._solve_with_backend(B)
            refused = None
            if not np.isfinite(X).all():
                # the improved two-level factorisation (iparm 24 = 10) does not refuse a pivot
                # that is not positive, as the classic one does (error -4): its factor holds NaN,
                # and so does every solve with it
                reason, error = "the solve was not finite", NotPositiveDefinite
            elif accept is None or (refused := accept(X)) is None:
                return X
            else:
                reason, error = refused, UnboundedSolution
            self._hand_over(reason, error)
            self._factor_or_hand_over(self._upper.data)

    def _solve_with_backend(self, B: np.ndarray) -> np.ndarray:
        if self.backend == "pardiso":
            # every column in one call: with the two-level factorisation (iparm 24) PARDISO
            # solves three columns faster than one call per column (bench/README.md, "Solver choice")
            self._impl.set_phase(33)
            X = self._impl._call_pardiso(self._upper, np.asfortranarray(B))
        elif self.backend == "qdldl":
            X = np.column_stack([self._impl.solve(B[:, c]) for c in range(B.shape[1])])
        else:
            X = self._impl.solve(B)
        return np.asarray(X).reshape(B.shape)

    def close(self) -> None:
        """Release the factor (PARDISO keeps it in MKL's own memory)."""
        if self.backend == "pardiso" and self._impl is not None:
            self._impl.free_memory(everything=True)
        self._impl = None

    def __enter__(self) -> SPDSolver:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _factor_pardiso(self, upper: sp.csr_matrix) -> None:
        import pypardiso

        dummy = np.zeros((self.n, 1), order="F")
        if self._impl is None:
            solver = pypardiso.PyPardisoSolver(mtype=2)  # real symmetric positive definite
            for number, value in PARDISO_IPARM.items():
                solver.set_iparm(number, value)
            solver.set_phase(11)  # ordering and symbolic analysis, once
            self._impl = solver
            self._call(upper, dummy)
        self._impl.set_phase(22)
        self._call(upper, dummy)

    def _call(self, upper: sp.csr_matrix, b: np.ndarray) -> None:
        import pypardiso

        try:
            self._impl._call_pardiso(upper, b)
        except pypardiso.pardiso_wrapper.PyPardisoError as exc:
            raise NotPositiveDefinite(str(exc)) from exc

    def _factor_qdldl(self, upper_csc: sp.csc_matrix) -> None:
        import qdldl

        try:
            if self._impl is None:
                self._impl = qdldl.Solver(upper_csc, upper=True)
            else:
                self._impl.update(upper_csc, upper=True)
        except (ValueError, RuntimeError) as exc:  # a zero pivot is a RuntimeError
            self._impl = None  # its factor is no use; the next factorisation starts afresh
            raise NotPositiveDefinite(str(exc)) from exc
