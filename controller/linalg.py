"""Dense linear algebra of the controller tick, straight through LAPACK.

The same LAPACK routines `numpy.linalg` calls (dgesdd, dgesv) from the same OpenBLAS, with the
workspace numpy asks dgesdd for, so the results are bit for bit numpy's, without its per-call
wrapping (some 10-15 µs a call on the tick's small matrices). Results are returned C-ordered
like numpy's: a product with a Fortran-ordered operand takes another BLAS path and rounds
differently. float64 only; failures raise `LinAlgError` as numpy does.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.linalg import LinAlgError
from scipy.linalg import lapack

_gesdd, _gesdd_lwork, _gesv = lapack.get_lapack_funcs(
    ("gesdd", "gesdd_lwork", "gesv"), dtype=np.float64
)


@cache
def _svd_workspace(rows: int, columns: int, compute_uv: int, full_matrices: int) -> int:
    """dgesdd's optimal workspace for a shape and job (a function of those alone), truncated to
    an integer as numpy does."""
    work, info = _gesdd_lwork(rows, columns, compute_uv=compute_uv, full_matrices=full_matrices)
    if info != 0:
        raise LinAlgError("SVD workspace query failed")
    return max(int(work), 1)


def svd(matrix: np.ndarray, full_matrices: bool = False) -> tuple[np.ndarray, ...]:
    """(u, s, vt) of ``matrix``, as `numpy.linalg.svd` (reduced unless ``full_matrices``)."""
    full = int(full_matrices)
    lwork = _svd_workspace(*matrix.shape, 1, full)
    u, s, vt, info = _gesdd(matrix, compute_uv=1, full_matrices=full, lwork=lwork)
    if info != 0:
        raise LinAlgError("SVD did not converge")
    return np.ascontiguousarray(u), s, np.ascontiguousarray(vt)


def pinv(matrix: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse, as `numpy.linalg.pinv` with its default cutoff (singular
    values below 1e-15 σ_max dropped) and its operations in its order."""
    u, s, vt = svd(matrix)
    large = s > 1e-15 * s.max()
    s = np.divide(1.0, s, where=large, out=s)
    s[~large] = 0.0
    return np.matmul(vt.T, np.multiply(s[:, None], u.T))


def singular_values(matrix: np.ndarray) -> np.ndarray:
    """Singular values of ``matrix``, descending, as `numpy.linalg.svd(compute_uv=False)`."""
    lwork = _svd_workspace(*matrix.shape, 0, 0)
    _, s, _, info = _gesdd(matrix, compute_uv=0, lwork=lwork)
    if info != 0:
        raise LinAlgError("SVD did not converge")
    return s


def solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with ``matrix`` x = ``rhs`` (a vector or columns), as `numpy.linalg.solve`."""
    _, _, x, info = _gesv(matrix, rhs)
    if info != 0:
        raise LinAlgError("Singular matrix")
    return np.ascontiguousarray(x)


def inv(matrix: np.ndarray) -> np.ndarray:
    """The inverse of a square ``matrix``, as `numpy.linalg.inv` (a solve against I)."""
    return solve(matrix, np.eye(len(matrix)))
