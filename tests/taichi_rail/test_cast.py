"""The f32 kernel's arrays (taichi_rail.kernels.cast, taichi_rail.packs.aligned_copy): float32,
C-contiguous and 64-byte aligned (the CPU's vector loads segfault otherwise), integer
arrays unchanged, and what the kernel wrote copied back into the host's float64 arrays."""

from __future__ import annotations

import numpy as np

from taichi_rail.kernels.cast import KernelArrays
from taichi_rail.kernels.contract import ExcitationData, StateData, WheelData
from taichi_rail.packs import ALIGN, aligned_copy, aligned_zeros


def test_aligned_copy_for_every_offset():
    buf = np.arange(40, dtype=np.float64)
    for start in range(8):  # misaligned views of the source
        a = buf[start:start + 13].reshape(13)
        b = aligned_copy(a, np.float32)
        assert b.dtype == np.float32 and b.flags.c_contiguous
        assert b.ctypes.data % ALIGN == 0
        np.testing.assert_array_equal(b, a.astype(np.float32))
    z = aligned_zeros((3, 5), np.float32)
    assert z.dtype == np.float32 and z.shape == (3, 5) and z.ctypes.data % ALIGN == 0


def test_groups_cast_and_copy_back():
    cast = KernelArrays(np.float32)
    wheels = WheelData(x=np.array([0.0, 2.5]), dof=np.array([0, 1], dtype=np.int32),
                       static_load=np.array([1e5, 1e5]), k_H=np.array([1e9, 1e9]),
                       delta_s=np.array([1e-4, 1e-4]))
    w32 = cast.group(wheels)
    assert w32.dof is wheels.dof  # integers pass unchanged
    for name in ("x", "static_load", "k_H", "delta_s"):
        a = getattr(w32, name)
        assert a.dtype == np.float32 and a.ctypes.data % ALIGN == 0
    assert cast.group(None) is None
    state = StateData(*(np.full((2, 3, 8), 1.0 / 3.0) for _ in range(4)))
    s32 = cast.group(state)
    s32.y[...] = 2.0
    s32.force[0, 0, 0] = 0.1
    cast.copy_back(state, s32)
    assert state.y.dtype == np.float64 and np.all(state.y == 2.0)
    assert state.force[0, 0, 0] == np.float64(np.float32(0.1))
    work = {"k1": np.ones((2, 3, 8))}
    w = cast.work(work)
    assert w["k1"].dtype == np.float32 and w["k1"].ctypes.data % ALIGN == 0


def test_copy_back_of_the_per_realisation_fields_only():
    # a moving window shifts the track's random supports (a pack field) in the kernel; the
    # constants stay the host's own float64 values
    cast = KernelArrays(np.float32)
    host = ExcitationData(profile=np.full((2, 5), 0.1), flat_phase=np.zeros((2, 1)),
                          flat_shape=np.full((1, 5), 0.1))
    kernel = cast.group(host)
    kernel.profile[...] = 0.5
    kernel.flat_shape[...] = 0.5
    cast.copy_back(host, kernel, pack_only=True)
    assert np.all(host.profile == 0.5)
    assert np.all(host.flat_shape == 0.1)
