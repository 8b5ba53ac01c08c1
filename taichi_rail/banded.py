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
