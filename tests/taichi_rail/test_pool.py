"""The model's constant arrays in pools (taichi_rail.kernels.pool), and the storage-buffer
count that Vulkan devices bound.

What must hold: a pooled array reads, in a kernel, exactly what the array holds (every
index of 1-, 2- and 3-D float64 and int32 arrays, against numpy, bit for bit: the pool is a
copy); a layout that does not match the data is refused; every kernel the package builds
binds at most 31 storage buffers (the bound of some Apple GPUs under MoltenVK; lavapipe's
is 32), and a device that allows fewer is refused with one message.
"""

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from taichi_rail import backend, kernels
from taichi_rail.integrators import INTEGRATORS
from taichi_rail.kernels import pool
from taichi_rail.kernels.contract import KernelData, kernel_field


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    backend.init("cpu")


@dataclass
class _Vehicle(KernelData):
    a: np.ndarray = kernel_field("f64", 2)
    idx: np.ndarray = kernel_field("i32", 1)


@dataclass
class _Track(KernelData):
    cube: np.ndarray = kernel_field("f64", 3)
    line: np.ndarray = kernel_field("f64", 1)
    per_realisation: np.ndarray = kernel_field("pack", 2)


def _groups():
    rng = np.random.default_rng(3)
    vehicle = _Vehicle(a=rng.standard_normal((3, 4)), idx=np.array([7, -2, 5], np.int32))
    track = _Track(cube=rng.standard_normal((2, 3, 5)), line=rng.standard_normal(6),
                   per_realisation=np.zeros((2, 1)))
    return {"vehicle": vehicle, "track": track}


def test_layout_places_each_constant_field_once_in_its_pool():
    groups = _groups()
    layout = pool.PoolLayout.of(groups)
    assert [(e.group, e.name, e.kind, e.offset) for e in layout.entries] == [
        ("vehicle", "a", "f64", 0), ("vehicle", "idx", "i32", 0),
        ("track", "cube", "f64", 12), ("track", "line", "f64", 42)]
    assert layout.sizes == (48, 3)
    f, i = layout.pools(groups)
    np.testing.assert_array_equal(f[12:42], groups["track"].cube.ravel())
    np.testing.assert_array_equal(i, groups["vehicle"].idx)
    assert pool.PoolLayout.of(groups, pooled=False).entries == ()


def test_a_layout_refuses_data_of_another_shape():
    groups = _groups()
    layout = pool.PoolLayout.of(groups)
    groups["track"].line = np.zeros(7)
    with pytest.raises(ValueError, match="track.line"):
        layout.pools(groups)


def test_pooled_arrays_read_what_the_arrays_hold_in_a_kernel():
    import taichi as ti

    groups = _groups()
    layout = pool.PoolLayout.of(groups)
    f, i = layout.pools(groups)
    out = np.zeros(3 * 4 + 3 + 2 * 3 * 5 + 6)

    @ti.kernel
    def read(pf: ti.types.ndarray(dtype=ti.f64, ndim=1),
             pi: ti.types.ndarray(dtype=ti.i32, ndim=1),
             res: ti.types.ndarray(dtype=ti.f64, ndim=1)):
        for _ in range(1):
            v, t = ti.static((layout.view("vehicle", None, pf, pi),
                              layout.view("track", None, pf, pi)))
            n = 0
            for r in range(3):  # run-time indices
                for c in range(4):
                    res[n] = v.a[r, c]
                    n += 1
            for r in ti.static(range(3)):  # compile-time indices
                res[n] = ti.cast(v.idx[r], ti.f64)
                n += 1
            for a in range(2):
                for b in range(3):
                    for c in range(5):
                        res[n] = t.cube[a, b, c]
                        n += 1
            for k in range(t.line.shape[0]):
                res[n] = t.line[k]
                n += 1

    read(f, i, out)
    v, t = groups["vehicle"], groups["track"]
    expected = np.concatenate([v.a.ravel(), v.idx.astype(float), t.cube.ravel(), t.line])
    np.testing.assert_array_equal(out, expected)


def test_a_pooled_array_needs_one_index_per_axis():
    a = pool.PooledArray(None, 0, (3, 4))
    with pytest.raises(IndexError, match="shape"):
        a[1]


@pytest.mark.parametrize("hook", [kernels.BandedTrackHook, kernels.MeshTrackHook])
@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test_every_kernel_fits_the_storage_buffers_of_small_vulkan_devices(hook, integrator):
    model = SimpleNamespace(track_hook_type=lambda: hook)
    assert kernels.storage_buffers(model, integrator) <= 31


def test_a_device_that_binds_too_few_buffers_is_refused(monkeypatch):
    small = backend.BackendSettings(arch="vulkan", threads=None, resolved="vulkan",
                                    device="a small device", storage_buffers=12)
    monkeypatch.setattr(backend, "ensure", lambda: small)
    model = SimpleNamespace(track_hook_type=lambda: kernels.MeshTrackHook)
    with pytest.raises(backend.BackendError, match="binds 1[0-9] storage buffers.*allows 12"):
        kernels.check_supported(model, "newmark")
    roomy = backend.BackendSettings(arch="vulkan", threads=None, resolved="vulkan",
                                    device="lavapipe", storage_buffers=32)
    monkeypatch.setattr(backend, "ensure", lambda: roomy)
    kernels.check_supported(model, "newmark")  # no refusal
