"""The model's constant arrays in two pooled buffers: one float64, one int32.

A Vulkan device binds each ndarray a kernel reads as a storage buffer, and a device allows a
stage a bounded number of them (``maxPerStageDescriptorStorageBuffers``: 32 on lavapipe,
31 on some Apple GPUs under MoltenVK). Past the bound Taichi 1.7.4 does not refuse: on
lavapipe the 33rd array is silently not written and a few more crash the driver's worker
thread (``scripts/lavapipe_buffer_limit.py`` shows both with a kernel of plain ndarrays).
The ensemble kernel with Newmark on a fixed mesh read 39 arrays.

So the arrays of the model groups (:class:`~taichi_rail.kernels.contract.VehicleData`,
``WheelData``, the track hook's, ``ExcitationData``, ``ImplicitData``) that are the same for
every realisation (kinds ``f64`` and ``i32``) travel in one flat array per dtype, and the
kernel reads them through :class:`PooledArray` views whose offsets and strides are
compile-time constants (:class:`PoolLayout`). Per-realisation (``pack``) arrays keep buffers
of their own. The kernel code does not change: ``model.track.K[i, q]`` reads the pool.
A layout is compiled once; the kernel keeps one compiled version per layout it meets
(:class:`~taichi_rail.kernels.builder.EnsembleKernel`), so a shape the compiled code does
not know can never be read with the wrong strides.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..packs import aligned_zeros

POOLED_KINDS = ("f64", "i32")
"""Kinds of a model group's field that travel in the pools (``pack`` fields do not)."""

MODEL_GROUPS = ("vehicle", "wheels", "track", "excitation", "implicit")
"""The kernel's model groups, in pool order (the state, work and record groups are written
by the kernel and keep their buffers)."""


@dataclass(frozen=True)
class PoolEntry:
    """One pooled field: ``group.name`` of ``kind``, at ``offset`` of its pool, C order.

    Attributes
    ----------
    group, name: the model group (:data:`MODEL_GROUPS`) and the field.
    kind: ``"f64"`` or ``"i32"``.
    offset: the index of its first element in the pool of its kind.
    shape: its array shape.
    """

    group: str
    name: str
    kind: str
    offset: int
    shape: tuple[int, ...]


@dataclass(frozen=True)
class PoolLayout:
    """Where every pooled field of the model lies (hashable: the compiled kernel's key).

    Attributes
    ----------
    entries: the pooled fields, group by group, field by field.
    sizes: elements of the ``f64`` and the ``i32`` pool (each at least 1).
    """

    entries: tuple[PoolEntry, ...]
    sizes: tuple[int, int]

    @classmethod
    def of(cls, groups: dict[str, Any], pooled: bool = True) -> PoolLayout:
        """The layout of the pooled fields of ``groups`` (group name -> its
        :class:`~taichi_rail.kernels.contract.KernelData`, or ``None`` where absent);
        ``pooled=False``: the empty layout (every field an argument of its own)."""
        entries = []
        sizes = {"f64": 0, "i32": 0}
        for group in MODEL_GROUPS:
            data = groups.get(group)
            if data is None or not pooled:
                continue
            for f in fields(data):
                kind = f.metadata["kind"]
                if kind not in POOLED_KINDS:
                    continue
                shape = tuple(int(s) for s in np.shape(getattr(data, f.name)))
                entries.append(PoolEntry(group, f.name, kind, sizes[kind], shape))
                sizes[kind] += int(np.prod(shape, dtype=np.int64))
        return cls(tuple(entries), (max(sizes["f64"], 1), max(sizes["i32"], 1)))

    def pools(self, groups: dict[str, Any], dtype: Any = np.float64
              ) -> tuple[np.ndarray, np.ndarray]:
        """The ``f64`` and ``i32`` pools holding the fields of ``groups`` (as given to
        :meth:`of`; their shapes must be this layout's); ``dtype``: the float pool's
        (the kernel's float type: float32 in an f32 process, 64-byte aligned there)."""
        out = {"f64": (np.zeros(self.sizes[0], dtype=np.float64) if dtype == np.float64
                       else aligned_zeros((self.sizes[0],), dtype)),
               "i32": np.zeros(self.sizes[1], dtype=np.int32)}
        for e in self.entries:
            a = np.asarray(getattr(groups[e.group], e.name))
            if a.shape != e.shape:
                raise ValueError(f"{e.group}.{e.name}: shape {a.shape}, the layout's {e.shape}")
            out[e.kind][e.offset:e.offset + a.size] = a.ravel()
        return out["f64"], out["i32"]

    def view(self, group: str, members: Any, pool_f64: Any, pool_i32: Any) -> GroupView:
        """The Taichi-scope view of model group ``group``: its pooled fields read from the
        pools (``pool_f64``, ``pool_i32``: the kernel's pool ndarrays), every other field
        from ``members`` (the group's argument pack, ``None`` where it has none)."""
        views = {e.name: PooledArray(pool_f64 if e.kind == "f64" else pool_i32, e.offset,
                                     e.shape)
                 for e in self.entries if e.group == group}
        return GroupView(views, members)


class PooledArray:
    """A read-only, C-ordered array view into a pool, for Taichi scope: ``a[i, j]`` reads
    ``pool[offset + i * shape[1] + j]`` (offset and strides are compile-time constants).

    Attributes
    ----------
    shape: the array's shape (Python ints).
    """

    def __init__(self, pool: Any, offset: int, shape: tuple[int, ...]) -> None:
        self.pool, self.offset, self.shape = pool, int(offset), tuple(shape)
        strides, step = [], 1
        for s in reversed(self.shape):
            strides.append(step)
            step *= s
        self.strides = tuple(reversed(strides))

    def __getitem__(self, index: Any) -> Any:
        from taichi.lang import impl

        index = index if isinstance(index, tuple) else (index,)
        if len(index) != len(self.shape):
            raise IndexError(f"{len(index)} indices for an array of shape {self.shape}")
        flat = self.offset
        for i, stride in zip(index, self.strides, strict=True):
            flat = flat + i * stride if stride != 1 else flat + i
        return impl.subscript(None, self.pool, flat)


class GroupView:
    """A model group in Taichi scope: each attribute a :class:`PooledArray` or the member
    of the group's argument pack."""

    def __init__(self, views: dict[str, PooledArray], members: Any) -> None:
        self._views, self._members = views, members

    def __getattr__(self, name: str) -> Any:
        views = self.__dict__.get("_views", {})
        if name in views:
            return views[name]
        members = self.__dict__.get("_members")
        if members is None:
            raise AttributeError(name)
        return getattr(members, name)
