"""Packs of realisations: SIMD across realisations on the CPU.

The ensemble kernel advances a *pack* of ``L`` realisations per parallel lane: every
per-realisation value is an ``L``-vector and every operation is element-wise over the pack,
so LLVM emits packed (AVX-512: 8 doubles per register) arithmetic for what was one scalar
per lane. Inside the kernel a per-realisation array of shape ``(R, ...)`` is laid out
``(R / L, ..., L)``, realisation-fastest inside a pack (:func:`to_packs`); all realisations
share the time, hence every wheel position, element and profile grid index, so a gather of a
pack is ``L`` contiguous loads.

``L`` is compile-time (:class:`~taichi_rail.kernels.KernelShape`). ``L = 1`` is the plain
one-realisation-per-lane kernel, the layout of the CUDA backend (lanes are threads there).
Each realisation's arithmetic is the same whatever its place in a pack and whatever the
number of realisations, so results do not depend on the chunk size (the last pack is padded
with copies of the last realisation, whose results are dropped).

Taichi notes (1.7.4, ``real_matrix_scalarize=False``, which :mod:`taichi_rail.backend` sets
on the CPU so that the packs stay LLVM vectors): unary operations on a float vector (``-a``,
``ti.abs``, ``ti.sqrt``, ``ti.cos``) abort the compiler there (an LLVM assertion, the
process dies), and so does ``a -= b`` (Taichi lowers it to an add of ``-b``). The kernel
code therefore writes ``a = a - b`` and ``0.0 - a``, and applies :func:`pack_functions`'
``vsqrt`` / ``vcos`` element by element (LLVM re-vectorises them); binary operations,
``+=``, comparisons, ``&``, ``ti.max``/``ti.min``, ``ti.floor`` and ``ti.select`` on vectors
compile.

On Vulkan (SPIR-V) Taichi 1.7.4 has no f64 ``cos``, ``sin``, ``exp``, ``log`` or ``pow``
(the code generator refuses them: "does not 64bits operation"); ``sqrt``, ``floor``,
``round``, ``abs``, min/max and the arithmetic compile. ``pack_functions(..., spirv=True)``
therefore gives a ``vcos`` written in those (:func:`poly_cos`), and the kernel uses no other
transcendental function (the Hertz law is ``d sqrt(d)``, not ``d ** 1.5``). Nor does the
kernel combine comparisons with ``&`` or ``|``: Taichi emits them to SPIR-V as
``OpBitwiseAnd`` on booleans, which the SPIR-V validator rejects (``spirv-val``: "Expected int
scalar or vector type as Result Type") and a driver may compile to anything; nested
``ti.select`` say the same on every backend (a select is exact, so the CPU's bits stay).
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from types import SimpleNamespace
from typing import Any

import numpy as np

CPU_PACK = 4
"""Realisations per lane on the CPU for a vehicle of more than :data:`FEW_WHEELS` wheels."""

CPU_PACK_FEW_WHEELS = 8
"""... and for at most :data:`FEW_WHEELS` wheels."""

FEW_WHEELS = 2
"""The kernel's compile time grows with ``L`` and the wheels: measured cold
(``benchmarks/README.md``, "Packs"), L = 4 / 8: flat wagon (2 wheels) 1.7 / 3.9 s, bogie-ch6
on fe-discrete (2) 3.8 / 6.7 s, class-181 on the bridge (4) 9.1 / 18.6 s; L = 8 runs
1.5-1.6x faster than L = 4 on each."""


def cpu_pack(n_w: int) -> int:
    """Realisations per lane on the CPU for a vehicle of ``n_w`` wheels."""
    return CPU_PACK_FEW_WHEELS if n_w <= FEW_WHEELS else CPU_PACK


ALIGN = 64
"""Byte alignment of every pack-layout array (Taichi loads an ``L``-vector with an aligned
vector load: an array aligned to less than ``8 L`` bytes segfaults)."""

PACKS = (1, 2, 4, 8, 16)
"""Allowed pack sizes: powers of two, so that every ``L``-vector of an aligned array is
aligned."""


def check_pack(L: object) -> int:
    """``L`` if it is an allowed pack size, else a ``ValueError`` naming the allowed ones."""
    if isinstance(L, bool) or not isinstance(L, (int, np.integer)) or L not in PACKS:
        raise ValueError(f"pack = {L!r} is not allowed: expected one of {list(PACKS)}")
    return int(L)


def padded(R: int, L: int) -> int:
    """``R`` rounded up to a multiple of ``L``."""
    return -(-R // L) * L


def aligned_zeros(shape: tuple[int, ...], dtype: Any = np.float64) -> np.ndarray:
    """A C-contiguous array of zeros (``dtype``, float64 by default) whose data start on an
    :data:`ALIGN` boundary."""
    n = int(np.prod(shape))
    size = np.dtype(dtype).itemsize
    buf = np.zeros(n + ALIGN // size, dtype=dtype)
    off = (-buf.ctypes.data % ALIGN) // size
    return buf[off:off + n].reshape(shape)


def aligned_copy(a: np.ndarray, dtype: Any) -> np.ndarray:
    """A copy of ``a`` as ``dtype``, C-contiguous, whose data start on an :data:`ALIGN`
    boundary (an f32 kernel's arrays: the CPU's aligned vector loads segfault otherwise)."""
    out = aligned_zeros(np.shape(a), dtype)
    out[...] = a
    return out


def line_columns(cols: int, L: int, rest: int = 1) -> int:
    """``cols`` rounded up so that a pack's ``cols x rest x L`` float64 fill whole cache lines
    of :data:`ALIGN` bytes (the padding of ``to_packs(..., own_lines=True)``); at least one
    line when ``cols`` is 0 (a state without DOFs, moving forces on the rigid track: no
    backend is handed an empty array)."""
    per_line = ALIGN // 8
    cols = max(cols, 1)
    while (cols * rest * L) % per_line:
        cols += 1
    return cols


def to_packs(a: np.ndarray, L: int, *, own_lines: bool = False) -> np.ndarray:
    """``(R, ...)`` -> ``(ceil(R / L), ..., L)`` float64 C-contiguous aligned copy,
    realisation ``p L + l`` at ``[p, ..., l]``; the last pack is filled with copies of
    realisation ``R - 1``.

    ``own_lines``: pad axis 1 with zeros so that every pack fills whole cache lines of
    :data:`ALIGN` bytes: for arrays the kernel writes, so that two threads never write into
    one cache line (false sharing: the flat wagon's 6-DOF state at one realisation per
    task ran 5x slower without it). :func:`from_packs` with ``shape`` drops the padding.
    """
    a = np.asarray(a, dtype=np.float64)
    R = a.shape[0]
    pad = padded(R, L) - R
    if pad:
        a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
    if own_lines and a.ndim > 1:
        cols = line_columns(a.shape[1], L, int(np.prod(a.shape[2:])))
        if cols > a.shape[1]:
            widths = [(0, 0)] * a.ndim
            widths[1] = (0, cols - a.shape[1])
            a = np.pad(a, widths)
    b = np.moveaxis(a.reshape((a.shape[0] // L, L) + a.shape[1:]), 1, -1)
    out = aligned_zeros(b.shape)
    out[...] = b
    return out


def from_packs(b: np.ndarray, R: int | None = None,
               shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Inverse of :func:`to_packs`: the first ``R`` realisations (``None``: all),
    ``(R, ...)`` C-contiguous; ``shape``: the trailing shape to keep (drops the padding of
    ``own_lines``)."""
    a = np.moveaxis(b, -1, 1)
    a = a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])[:R]  # (not -1: may be empty)
    if shape is not None:
        a = a[(slice(None),) + tuple(slice(0, k) for k in shape)]
    return np.ascontiguousarray(a)


COS_TERMS = 9
"""Terms of the Taylor series of cos and sin on ``|r| <= pi/4`` in :func:`poly_cos`: the
first term left out is below ``(pi/4)^18 / 18! = 1.0e-18`` (cos) and
``(pi/4)^19 / 19! = 4.1e-20`` (sin), far below the rounding of a double near 1."""

PIO2_PARTS = (1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21)
"""pi/2 as a sum of three doubles for the Cody-Waite reduction of the argument: the first
two hold 33 significant bits each (pi/2 and then the remainder, rounded), so ``n`` times
either is exact for ``|n| < 2**20``; the third is the rest, rounded to a double."""


def poly_cos(ti: Any, fp: Any = None) -> Any:
    """``cos(x)`` of an f64 scalar from arithmetic alone, for backends without an f64
    ``cos`` (SPIR-V): ``x = n pi/2 + r`` with ``|r| <= pi/4`` (``n`` rounded, ``r`` by
    :data:`PIO2_PARTS`), then ``+-cos r`` or ``+-sin r`` by ``n mod 4`` from their Taylor
    series (:data:`COS_TERMS` terms, Horner). Measured against numpy's ``cos``: on Vulkan
    (lavapipe) at most 1.1e-16 absolute for ``|x| <= 1000``; on the CPU, whose fast-math
    may regroup the reduction, 3.3e-16 for ``|x| <= 7`` (the wheel flat's ``[0, 2 pi]``)
    and 9.2e-14 at ``|x|`` near 1000 (``tests/taichi_rail/test_packs.py``). ``fp``: the
    float type (``None``: ``ti.f64``)."""
    import math

    c_cos = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(COS_TERMS))
    c_sin = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(COS_TERMS))
    hi, mid, lo = PIO2_PARTS
    f64 = ti.f64 if fp is None else fp
    TWO_OVER_PI = 0.6366197723675814

    @ti.func
    def cos_of(x):
        n = ti.round(x * TWO_OVER_PI)
        r = ((x - n * hi) - n * mid) - n * lo
        r2 = r * r
        c = ti.cast(c_cos[COS_TERMS - 1], f64)
        s = ti.cast(c_sin[COS_TERMS - 1], f64)
        for k in ti.static(range(COS_TERMS - 2, -1, -1)):
            c = c * r2 + c_cos[k]
            s = s * r2 + c_sin[k]
        s = s * r
        q = n - 4.0 * ti.floor(n * 0.25)  # n mod 4, in 0 ... 3
        out = c
        if q == 1.0:
            out = -s
        elif q == 2.0:
            out = -c
        elif q == 3.0:
            out = s
        return out

    return cos_of


def _in_buffer(M: Any) -> bool:
    """Whether ``M`` is a kernel's buffered force rows
    (:class:`taichi_rail.kernels.wheel_rows.ForceRows`, which says so), not a register
    matrix."""
    return bool(getattr(M, "rows_in_buffer", False))


def pack_functions(ti: Any, L: int, spirv: bool = False, fp: Any = None) -> SimpleNamespace:
    """The Taichi types and functions the kernel and the track hooks use on packs of ``L``.

    ``pack_array(ndim)`` the kernel argument type of a pack-layout array (an ndarray of
    ``L``-vectors: numpy ``(R / L, ..., L)``, aligned, see :func:`to_packs`); ``ld(u, p, i)``
    the ``L``-vector ``u[p, i]``; ``put(u, p, i, x)``, ``add(u, p, i, x)`` store / add ``x``
    there (plain, not atomic: a lane owns its pack); ``ld4``/``put4`` the same at
    ``u[p, j, q]``; ``row(M, i)`` row ``i`` of a register matrix ``M`` (rows: DOFs or wheels,
    columns: the pack; ``i`` compile-time), ``row_at(M, i)`` the same for a run-time ``i``
    and ``set_row(M, i, x)`` / ``set_row_at`` (run-time ``i``), ``row``, ``row_at`` and
    ``set_row_at`` also of the rows a SPIR-V kernel keeps in a buffer
    (:class:`taichi_rail.kernels.wheel_rows.ForceRows`); ``splat(x)`` a scalar on
    every realisation;
    ``vsqrt``/``vcos`` element-wise; ``spirv``: ``vcos`` by :func:`poly_cos` in f64 (for
    Vulkan, which has no f64 ``cos``; the CPU and CUDA, and f32 everywhere, keep the
    library's ``cos``). ``fp``: the kernel's float type, ``fp`` of the namespace (``None``:
    ``ti.f64``; ``ti.f32`` in a process initialised for f32,
    :func:`taichi_rail.backend.init`).
    """
    f64 = ti.f64 if fp is None else fp
    lanes = tuple(range(L))
    vec = ti.types.vector(L, f64)

    def pack_array(ndim: int) -> Any:
        return ti.types.ndarray(dtype=vec, ndim=ndim)

    @ti.func
    def ld(u: ti.template(), p, i):
        return u[p, i]

    @ti.func
    def put(u: ti.template(), p, i, x):
        u[p, i] = x

    @ti.func
    def add(u: ti.template(), p, i, x):
        u[p, i] = u[p, i] + x

    @ti.func
    def ld4(u: ti.template(), p, j, q):
        return u[p, j, q]

    @ti.func
    def put4(u: ti.template(), p, j, q, x):
        u[p, j, q] = x

    # rows of a register matrix, or of the forces a SPIR-V kernel keeps in a buffer
    # (taichi_rail.kernels.wheel_rows.ForceRows: its array and pack), chosen at compile time
    @ti.func
    def row(M, i: ti.template()):
        if ti.static(_in_buffer(M)):
            return ld(M.array, M.p, i)
        else:
            return ti.Vector([M[i, l] for l in ti.static(lanes)], dt=f64)

    @ti.func
    def row_at(M, i):
        if ti.static(_in_buffer(M)):
            return ld(M.array, M.p, i)
        else:
            return ti.Vector([M[i, l] for l in ti.static(lanes)], dt=f64)

    @ti.func
    def set_row_at(M: ti.template(), i, x):
        if ti.static(_in_buffer(M)):
            put(M.array, M.p, i, x)
        else:
            for l in ti.static(lanes):
                M[i, l] = x[l]

    @ti.func
    def set_row(M: ti.template(), i: ti.template(), x):
        for l in ti.static(lanes):
            M[i, l] = x[l]

    @ti.func
    def splat(x):
        return ti.Vector.zero(f64, L) + x

    @ti.func
    def vsqrt(x):
        return ti.Vector([ti.sqrt(x[l]) for l in ti.static(lanes)], dt=f64)

    cos_of = poly_cos(ti, f64) if spirv and f64 == ti.f64 else ti.cos

    @ti.func
    def vcos(x):
        return ti.Vector([cos_of(x[l]) for l in ti.static(lanes)], dt=f64)

    return SimpleNamespace(L=L, fp=f64, pack_array=pack_array, ld=ld, put=put, add=add, ld4=ld4,
                           put4=put4, row=row, row_at=row_at, set_row=set_row,
                           set_row_at=set_row_at, splat=splat,
                           vsqrt=vsqrt, vcos=vcos)
