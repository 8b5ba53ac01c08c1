"""The host's float64 kernel arrays as the kernel's float type, around an f32 launch
(docs/architecture.md, "Single precision").

The host side stays float64 in an f32 process (profiles, plans, the static state, the pack
layout of :mod:`taichi_rail.packs`, statistics from the records). An f32 kernel
(:class:`~taichi_rail.kernels.builder.EnsembleKernel` with ``dtype`` float32) is handed, for
each launch, a copy of every float64 array of its argument groups as float32, C-contiguous
and 64-byte aligned (:func:`taichi_rail.packs.aligned_copy`: the CPU backend loads an
``L``-vector with an aligned vector load, and segfaults on a misaligned array); what the
kernel writes (the state, the work and the record arrays, and the track's per-realisation
arrays: a moving window shifts its random supports with the mesh) is copied back after it.
Integer arrays and ``None`` groups pass unchanged.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace
from typing import Any

import numpy as np

from ..packs import aligned_copy


class KernelArrays:
    """Casts for one launch of a kernel whose float arrays are ``dtype``.

    Parameters
    ----------
    dtype: the kernel's numpy float type (``numpy.float32``).
    """

    def __init__(self, dtype: Any) -> None:
        self.dtype = np.dtype(dtype)

    def array(self, a: Any) -> Any:
        """``a`` as an aligned ``dtype`` copy if it is a float64 numpy array, else ``a``."""
        if isinstance(a, np.ndarray) and a.dtype == np.float64:
            return aligned_copy(a, self.dtype)
        return a

    def group(self, data: Any) -> Any:
        """A copy of the argument group ``data`` (a
        :class:`~taichi_rail.kernels.contract.KernelData`) with its float64 arrays cast
        (:meth:`array`); ``None`` stays ``None``."""
        if data is None or not is_dataclass(data):
            return data
        return replace(data, **{f.name: self.array(getattr(data, f.name))
                                for f in fields(data)})

    def work(self, work: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The integrator's work arrays, cast (:meth:`array`)."""
        return {name: self.array(a) for name, a in work.items()}

    @staticmethod
    def copy_back(host: Any, kernel: Any, pack_only: bool = False) -> None:
        """Write the arrays of the cast group ``kernel`` back into the host group ``host``
        (float64, in place) where :meth:`group` copied them; ``pack_only``: only its
        per-realisation (``pack``) fields."""
        for f in fields(host):
            if pack_only and f.metadata.get("kind") != "pack":
                continue
            a, b = getattr(host, f.name), getattr(kernel, f.name)
            if isinstance(a, np.ndarray) and b is not a:
                a[...] = b
