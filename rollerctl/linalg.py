"""Small-array helpers of the per-tick math: cross-product matrices, clamps, row-wise dots.

NumPy's generic entry points (``np.clip``, ``np.einsum``, ``np.cross``, ``np.linalg.eigh``)
pay a dispatch cost of several microseconds that exceeds the arithmetic on the 3-vectors and
6 × 6 matrices of a hand; these are the same operations through the direct ufuncs, matmul
and LAPACK.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dsyevd

__all__ = ["LEVI_CIVITA", "clamp", "row_dot", "skew", "symmetric_eigen"]

#: The Levi-Civita symbol ε_ijk (3, 3, 3).
LEVI_CIVITA = np.zeros((3, 3, 3))
LEVI_CIVITA[0, 1, 2] = LEVI_CIVITA[1, 2, 0] = LEVI_CIVITA[2, 0, 1] = 1.0
LEVI_CIVITA[0, 2, 1] = LEVI_CIVITA[2, 1, 0] = LEVI_CIVITA[1, 0, 2] = -1.0
_SKEW = -LEVI_CIVITA.transpose(2, 0, 1).reshape(3, 9)  # [v]×_ij = −ε_ijk v_k


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3): ``skew(a) @ b == a × b``."""
    v = np.asarray(v, dtype=float)
    return (v @ _SKEW).reshape(*v.shape, 3)


def clamp(x: np.ndarray | float, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
    """``x`` brought within ``[lo, hi]``, elementwise (``np.clip``'s values)."""
    return np.minimum(np.maximum(x, lo), hi)


def symmetric_eigen(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix (LAPACK dsyevd).

    Raises:
        np.linalg.LinAlgError: LAPACK did not converge.
    """
    eigval, eigvec, info = dsyevd(a)
    if info != 0:
        raise np.linalg.LinAlgError(f"dsyevd: info {info}")
    return eigval, eigvec


def row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products (K,) of two (K, 3) arrays."""
    return (a * b).sum(axis=1)
