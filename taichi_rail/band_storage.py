"""Banded matrices in the row storage the kernels use, and the dense conversions.

Row storage of a square ``A`` (n, n) with half-bandwidth ``b``: ``out[i, b + k - i] = A[i, k]``
for ``|k - i| <= b`` (n, 2 b + 1), zero where ``k`` falls outside ``[0, n)``. The frequency
domain's banded solves, the co-moving tracks' kernel hook and the fixed meshes share it.
"""

from __future__ import annotations

import numpy as np


def to_band(A: np.ndarray, band: int) -> np.ndarray:
    """Banded storage (n, 2 band + 1) of a square ``A`` (n, n): ``out[i, band + k - i] =
    A[i, k]`` for ``|k - i| <= band``, zero where ``k`` falls outside ``[0, n)``."""
    n = A.shape[0]
    out = np.zeros((n, 2 * band + 1))
    for q in range(2 * band + 1):
        off = q - band
        i = np.arange(max(0, -off), min(n, n - off))
        out[i, q] = A[i, i + off]
    return out


def from_band(B: np.ndarray, n: int | None = None) -> np.ndarray:
    """The dense (n, n) matrix of banded storage ``B`` (n, 2 band + 1) (inverse of
    :func:`to_band`)."""
    n = B.shape[0] if n is None else n
    band = (B.shape[1] - 1) // 2
    A = np.zeros((n, n))
    for q in range(B.shape[1]):
        off = q - band
        i = np.arange(max(0, -off), min(n, n - off))
        A[i, i + off] = B[i, q]
    return A


def bandwidth(*mats: np.ndarray) -> int:
    """Largest ``|i - k|`` over the nonzero entries of the square matrices ``mats``."""
    b = 0
    for A in mats:
        i, k = np.nonzero(A)
        if i.size:
            b = max(b, int(np.max(np.abs(i - k))))
    return b


def triangular_factor(A: np.ndarray, band: int) -> np.ndarray:
    """``A = L U`` without pivoting, scaled so that ``diag(L) = diag(U) = sqrt(diag(D))``
    (``A = L' D U'`` with unit triangles), in the kernels' factor storage (n, 2 band + 1):
    column ``q < band``: ``L[i, i - band + q]`` (0 outside), column ``band``: ``1 / L[i, i]``,
    column ``band + q`` (q = 1 ... band): ``U[i, i + q]`` (0 outside).

    For a symmetric positive definite ``A`` this is its Cholesky factor (``U = Lᵀ``). For a
    non-symmetric ``A`` it needs positive pivots, which a matrix with a positive definite
    symmetric part has (the convected beam's effective matrix below the critical speed):
    a ``ValueError`` names the pivot otherwise. Solve ``A x = f`` with
    :func:`solve_factored`.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    W = from_band(to_band(A, band), n)  # the band only (anything outside is not used)
    Lo = np.zeros((n, n))
    Up = np.zeros((n, n))
    for i in range(n):
        hi = min(n, i + band + 1)
        pivot = W[i, i]
        if not pivot > 0.0:
            raise ValueError(f"pivot {i} = {pivot!r} of the banded factor is not > 0: the "
                             "matrix needs a positive definite symmetric part")
        s = np.sqrt(pivot)
        Lo[i, i] = Up[i, i] = s
        Up[i, i + 1:hi] = W[i, i + 1:hi] / s
        Lo[i + 1:hi, i] = W[i + 1:hi, i] / s
        W[i + 1:hi, i + 1:hi] -= np.outer(Lo[i + 1:hi, i], Up[i, i + 1:hi])
    out = np.zeros((n, 2 * band + 1))
    for q in range(band):
        d = band - q
        i = np.arange(d, n)
        out[i, q] = Lo[i, i - d]
    out[:, band] = 1.0 / np.diagonal(Lo)
    for q in range(1, band + 1):
        i = np.arange(0, n - q)
        out[i, band + q] = Up[i, i + q]
    return out


def solve_factored(F: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``x`` with ``A x = f`` for the factor storage ``F`` (n, 2 band + 1) of
    :func:`triangular_factor` and right-hand sides ``f`` (..., n): forward, then back
    substitution, in the kernels' order."""
    n = F.shape[0]
    band = (F.shape[1] - 1) // 2
    x = np.array(f, dtype=float, copy=True)
    for i in range(n):
        acc = x[..., i]
        for q in range(band):
            k = i - band + q
            if k >= 0:
                acc = acc - F[i, q] * x[..., k]
        x[..., i] = acc * F[i, band]
    for i in range(n - 1, -1, -1):
        acc = x[..., i]
        for q in range(1, band + 1):
            if i + q < n:
                acc = acc - F[i, band + q] * x[..., i + q]
        x[..., i] = acc * F[i, band]
    return x
