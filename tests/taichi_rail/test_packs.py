"""Packs of realisations per lane (taichi_rail.packs): layout, pack sizes, lane independence.

What must hold whatever the pack size ``L``: the results of a realisation depend neither on
``L`` beyond round-off (checked against ``L = 1`` to 1e-12 of each quantity's scale: the
pack code reassociates nothing by itself, only LLVM's fast-math contraction may differ)
nor, bit for bit, on its place in a pack (the chunk size moves realisations between lanes,
and docs/campaign.md says the chunk does not change results). The permutation tests are that
second property: realisations run in another order give the same bits.
"""

import math

import numpy as np
import pytest

from taichi_rail import backend, fixed_mesh_model, kernels, packs
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.contact import HertzContact
from taichi_rail.integrators import stable_dt, stable_dt_for
from taichi_rail.records import Records
from taichi_rail.system import System, assemble
from taichi_rail.tracks import DiscreteMassTrack
from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
from taichi_rail.vehicles import vehicle_preset


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    backend.init("cpu")


def test_to_packs_pads_with_the_last_realisation_and_round_trips():
    a = np.arange(5 * 3 * 2, dtype=float).reshape(5, 3, 2)
    b = packs.to_packs(a, 4)
    assert b.shape == (2, 3, 2, 4)
    assert b.ctypes.data % packs.ALIGN == 0 and b.flags.c_contiguous
    np.testing.assert_array_equal(b[0, ..., 1], a[1])
    for lane in range(1, 4):  # realisation 4 and its three copies
        np.testing.assert_array_equal(b[1, ..., lane], a[4])
    np.testing.assert_array_equal(packs.from_packs(b, 5), a)
    np.testing.assert_array_equal(packs.from_packs(packs.to_packs(a, 1)), a)


@pytest.mark.parametrize("bad", [0, 3, 6, True, 4.0, "4"])
def test_pack_sizes_are_powers_of_two(bad):
    with pytest.raises(ValueError, match="pack"):
        packs.check_pack(bad)


def test_default_pack_on_the_cpu():
    assert backend.pack_size(2) == packs.CPU_PACK_FEW_WHEELS == 8
    assert backend.pack_size(4) == packs.CPU_PACK == 4


def test_backend_avoids_the_loop_invariant_load_bug():
    """Taichi 1.7.4 with ``cache_loop_invariant_global_vars`` on (its default) hoists the
    load of a vector-typed ndarray out of a loop that also stores into it through a
    constant index, and returns zeros here; :mod:`taichi_rail.backend` switches it off."""
    import taichi as ti

    L = 4
    pk = packs.pack_functions(ti, L)

    @ti.kernel
    def k(u: pk.pack_array(2), acc: pk.pack_array(2), out: pk.pack_array(2)):
        for p in range(u.shape[0]):
            for _ in range(3):
                for i in ti.static(range(2)):
                    pk.put(acc, p, i, pk.splat(1.0) - 0.5 * pk.ld(u, p, i))
                for i in range(2):
                    pk.add(out, p, i, pk.ld(acc, p, i))

    u, acc, out = (packs.aligned_zeros((2, 2, L)) for _ in range(3))
    u[...] = 1.0
    k(u, acc, out)
    np.testing.assert_array_equal(out, 1.5)


def _scale_diff(a, b):
    a, b = np.nan_to_num(a), np.nan_to_num(b)
    scale = np.maximum(np.max(np.abs(b), axis=0, keepdims=True), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def _run(model, dt, prof, st0, steps, pack, order):
    """Advance realisations ``order`` of ``st0``/``prof`` with ``pack``; outputs in that
    order."""
    st = EnsembleState(*(np.ascontiguousarray(getattr(st0, k)[order])
                         for k in ("y", "v", "a_prev", "force")),
                       support=None if st0.support is None
                       else np.ascontiguousarray(st0.support[order]))
    p = ProfileGrid(np.ascontiguousarray(prof.values[order]), prof.dx, prof.x0,
                    None if prof.flat_phase is None
                    else np.ascontiguousarray(prof.flat_phase[order]), prof.flat_shape)
    R = len(order)
    rec = Records.empty(R, model.n_w, n_track=getattr(model, "n_track_stats", 1),
                        histories=R, n_hist=steps // 10, every=10, level=1000.0)
    kernels.advance(model, "rk4", st, rec, p, steps=steps, dt=dt, pack=pack)
    return (st.y, st.v, st.force, rec.stats, rec.track, rec.history)


def _wagon_with_flats(R=5, steps=400):
    """The flat wagon on discrete masses at 40 m/s, random profiles, a wheel flat of a
    different phase on the leading wheel of every realisation (loss of contact: selects
    in the contact law)."""
    system = System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(), 40.0)
    model = build_model(system)
    dt = stable_dt(assemble(system), "rk4")
    rng = np.random.default_rng(3)
    dx = 0.05
    x0 = 2 * dx - model.wheel_x.min()
    n = int((x0 + 40.0 * dt * steps) / dx) + 8
    values = np.cumsum(rng.normal(0.0, 2e-5, (R, n)), axis=1)
    shape = np.zeros((model.n_w, 3))
    shape[0] = (0.09, 0.0012, 2 * math.pi * 0.46)
    phase = np.zeros((R, model.n_w))
    phase[:, 0] = np.linspace(0.02, 0.30, R)
    prof = ProfileGrid(values, dx, x0, phase, shape)
    xi0 = prof.at(np.broadcast_to(x0 + model.wheel_x, (R, model.n_w)).copy())
    xi0 = xi0 + prof.flat_depth(0.0)
    return model, dt, prof, EnsembleState.at_rest(model, xi0), steps


def test_pack_sizes_agree_to_round_off_on_the_wagon():
    model, dt, prof, st0, steps = _wagon_with_flats()
    order = np.arange(5)
    base = _run(model, dt, prof, st0, steps, 1, order)
    assert np.max(base[3][:, 0, 5]) > 0.0  # a flat made a wheel lose contact
    for L in (2, 4, 8):
        out = _run(model, dt, prof, st0, steps, L, order)
        for a, b in zip(out, base, strict=True):
            assert _scale_diff(a, b) < 1e-12


def test_a_realisation_does_not_depend_on_its_lane_wagon():
    model, dt, prof, st0, steps = _wagon_with_flats()
    order = np.arange(5)
    perm = np.array([4, 0, 3, 1, 2])
    base = _run(model, dt, prof, st0, steps, None, order)
    moved = _run(model, dt, prof, st0, steps, None, perm)
    for a, b in zip(moved[:5], base[:5], strict=True):
        np.testing.assert_array_equal(a, b[perm])


def test_a_realisation_does_not_depend_on_its_lane_fe_lift_off_hung_sleepers():
    """bogie-ch6 on fe-discrete with lift-off and hung sleepers differing per realisation
    (the support selects of the mesh hook), 200 steps over them, run in two orders."""
    track = FEDiscreteTrack(**THESIS_MESH, lift_off=True)
    model = fixed_mesh_model.build_mesh_model(
        System(vehicle_preset("bogie-ch6"), track, HertzContact(), 40.0), x_lead0=21.0)
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    R = 5
    support = np.ones((R, track.n_sleepers))
    for r in range(1, R):
        support[r, 35:35 + r] = 0.0
    y = np.ascontiguousarray(fixed_mesh_model.static_equilibrium(model, np.zeros((R, model.n_w)),
                                                           support))
    P = np.ascontiguousarray(model.contact_force(model.compression(y, np.zeros((R, model.n_w)))))
    st0 = EnsembleState(y, np.zeros_like(y), np.zeros_like(y), P, support=support)
    prof = ProfileGrid(np.zeros((R, 200)), 0.05, 4.0)
    perm = np.array([2, 4, 0, 1, 3])
    base = _run(model, dt, prof, st0, 200, None, np.arange(R))
    moved = _run(model, dt, prof, st0, 200, None, perm)
    assert np.all(np.diff(base[4][:, 2]) != 0.0)  # the hung sleepers changed the rail moment
    for a, b in zip(moved, base, strict=True):
        np.testing.assert_array_equal(a, b[perm])


def test_polynomial_cos_of_the_spirv_kernels():
    """``vcos`` of Vulkan kernels (``pack_functions(..., spirv=True)``: SPIR-V has no f64
    cos) against numpy's cos on the CPU, over ``|x| <= 7`` (the wheel flat's argument is in
    ``[0, 2 pi]``): within 5e-16 absolute (measured 3.3e-16: a few roundings of the Horner
    sums; the CPU's fast-math may regroup the Cody-Waite reduction, which on Vulkan keeps
    1.1e-16 up to ``|x| = 1000``). The CPU and CUDA keep the library's cos."""
    import taichi as ti

    x = np.linspace(-7.0, 7.0, 20001)
    L = 4
    pk = packs.pack_functions(ti, L, spirv=True)
    src = packs.aligned_zeros((x.size // L + 1, 1, L))
    src.reshape(-1)[:x.size] = x
    out = packs.aligned_zeros(src.shape)

    @ti.kernel
    def k(a: pk.pack_array(2), o: pk.pack_array(2)):
        for p in range(a.shape[0]):
            pk.put(o, p, 0, pk.vcos(pk.ld(a, p, 0)))

    k(src, out)
    got = out.reshape(-1)[:x.size]
    assert np.max(np.abs(got - np.cos(x))) <= 5e-16
    # the quadrant selection: exact at the multiples of pi/2 up to the reduction's rounding
    assert abs(got[np.argmin(np.abs(x - np.pi))] + 1.0) < 1e-7
