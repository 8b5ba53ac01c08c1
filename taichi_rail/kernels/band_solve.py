"""The banded solve in Taichi: forward and back substitution with a triangular factor, the
kernel twin of :func:`taichi_rail.band_storage.solve_factored`, shared by both track hooks."""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from typing import Any


def factor_solve_function(ti: Any, pk: Any, nv: int, nt: int, b: int) -> Any:
    """The ``@ti.func`` ``solve(out, r, F)`` that overwrites the track DOFs ``nv ... nv + nt
    - 1`` of pack ``r`` of ``out`` with ``x``, ``A x = out``, for the factor storage ``F``
    (nt, 2 b + 1) of :func:`taichi_rail.band_storage.triangular_factor` (forward, then back
    substitution; the numpy twin is :func:`taichi_rail.band_storage.solve_factored`)."""
    ld, put, splat = pk.ld, pk.put, pk.splat

    @ti.func
    def solve(out: ti.template(), r, F: ti.template()):
        # the last b results of each sweep stay in registers (w[0] the oldest): the
        # recurrence then waits on arithmetic, not on a store and reload of what it just
        # wrote (a latency-bound sweep ran at ~30 cycles per row with the reload); before
        # the first b rows the window holds zeros, which meet zero coefficients there
        w = [splat(0.0) for _ in ti.static(range(max(b, 1)))]
        for i in range(nt):
            acc = ld(out, r, nv + i)
            for q in ti.static(range(b)):
                acc = acc - F[i, q] * w[q]
            x = acc * F[i, b]
            put(out, r, nv + i, x)
            for q in ti.static(range(b - 1)):
                w[q] = w[q + 1]
            if ti.static(b > 0):
                w[b - 1] = x
        for q in ti.static(range(b)):
            w[q] = splat(0.0)
        for ii in range(nt):
            i = nt - 1 - ii
            acc = ld(out, r, nv + i)
            for q in ti.static(range(1, b + 1)):
                acc = acc - F[i, b + q] * w[q - 1]
            x = acc * F[i, b]
            put(out, r, nv + i, x)
            for q in ti.static(range(b - 1, 0, -1)):
                w[q] = w[q - 1]
            if ti.static(b > 0):
                w[0] = x

    return solve
