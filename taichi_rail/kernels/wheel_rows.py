"""The contact forces and wheel positions of a pack, in registers or in a buffer.

The kernel keeps a pack's contact forces ``P`` (wheel, pack) in a register matrix and the
wheels' positions ``xs`` in a register vector. Loops over the wheels run at run time where
there are more than :data:`~taichi_rail.kernels.contract.UNROLL_WHEELS` of them (trains,
bogies on a fixed mesh), so those loops index the two local arrays by a run-time wheel
index. On SPIR-V, Mesa's llvmpipe (lavapipe) compiles such an index into a local array
very slowly: ``scripts/lavapipe_dynamic_index.py`` measures 27 s for one 20-vector indexed
at run time at 10 places, against 0.7 s for the same reads from a buffer; the kernel of a
20-wheel train on a bridge indexes its forces and positions at about 15 places and did
not compile in an hour.

So a kernel compiled for SPIR-V with more wheels than are unrolled (:func:`in_buffer`)
keeps the forces in the pack's rows of the state's force array (``state.force``, which
holds them between launches anyway) and evaluates a wheel's position where it is read
(``c t + x_j - xoff``, the operations of the register vector). Everything else keeps the
registers, so the CPU's and CUDA's kernels are unchanged to the bit. The two classes here
are read in Taichi scope like the register matrix and vector they stand for
(``P[j, l]``, ``xs[j]``; rows through :func:`taichi_rail.packs.pack_functions`' ``row``,
``row_at``, ``set_row_at``, which dispatch on them at compile time). The kernel makes its
:class:`ForceRows` once, in the compile-time bundle of its model; a
:class:`WheelPositions` is made where the positions are asked for, a Python call in Taichi
scope that Taichi warns of (:data:`QUIET_CONSTRUCTION` silences exactly that warning).
"""

from __future__ import annotations

import warnings
from typing import Any

from .contract import UNROLL_WHEELS

QUIET_CONSTRUCTION = r'.*Calling non-taichi function "WheelPositions"'
"""The message of the warning Taichi gives for making a :class:`WheelPositions` in Taichi
scope (the constructor only keeps its arguments: there is nothing for Taichi to
transform), ignored."""
warnings.filterwarnings("ignore", message=QUIET_CONSTRUCTION, category=SyntaxWarning)


def in_buffer(spirv: bool, n_w: int) -> bool:
    """Whether the kernel keeps its forces and positions in a buffer: on SPIR-V, with more
    than :data:`UNROLL_WHEELS` wheels (fewer are unrolled, and their kernels compiled fast
    on lavapipe with registers)."""
    return bool(spirv) and n_w > UNROLL_WHEELS


class ForceRows:
    """The contact forces [N] of pack ``p`` in the pack-layout array ``array`` (Taichi scope:
    ``array[p, j]`` is wheel ``j``'s ``L``-vector), read like the register matrix ``P``.

    Attributes
    ----------
    array: the kernel's force array (``state.force``; shape (packs, n_w) of L-vectors).
    p: the pack index (a Taichi expression).
    """

    _data_oriented = True  # Taichi passes it through assignments and calls as it is
    rows_in_buffer = True  # what taichi_rail.packs' row functions dispatch on

    def __init__(self, array: Any, p: Any) -> None:
        self.array, self.p = array, p

    def __getitem__(self, index: Any) -> Any:
        from taichi.lang import impl

        j, lane = index
        return impl.subscript(None, impl.subscript(None, self.array, self.p, j), lane)


class WheelPositions:
    """The wheels' positions [m] on the track's mesh, ``xs[j] = c t + x_j - xoff``, evaluated
    where they are read (the operations of the kernel's register vector, in its order).

    Attributes
    ----------
    t: the time [s]; c: the speed [m/s]; wx: the wheels' offsets ``x_j`` [m] (a Taichi-scope
    array of n_w); xoff: the moving window's origin [m] (Taichi expressions).
    """

    _data_oriented = True

    def __init__(self, t: Any, c: Any, wx: Any, xoff: Any) -> None:
        self.t, self.c, self.wx, self.xoff = t, c, wx, xoff

    def __getitem__(self, j: Any) -> Any:
        from taichi.lang import impl

        return self.c * self.t + impl.subscript(None, self.wx, j) - self.xoff
