"""The fixed-mesh peers (benchmarks/peers/mesh_numba.py, mesh_jax.py) agree with the numpy
reference (taichi_rail.reference.advance), and bench_mesh reports a failed or missing peer
without a rate.

Fast: 2 realisations, 50 steps (numba's compilation included: ~10 s in all with a cold
cache). numba and JAX are
only in the ``bench`` extra: their tests skip cleanly without them.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import bench_mesh

R, STEPS = 2, 50
CASES = [("fe-discrete", 0), ("bridge", 0), ("bridge", 5000)]
"""(problem, first step). The bridge's check from the start sees little of the deck (the
leading wheel is next to the abutment for the first steps); started at step 5000 from the
static state (a wheel at mid-span on an undeflected deck: a transient), the track terms and
the time offset are exercised too."""


@pytest.fixture(scope="module", params=CASES, ids=[f"{p}-{s}" for p, s in CASES])
def case(request):
    """(model, dt, profiles, state0, reference state after STEPS steps)."""
    from taichi_rail import reference
    from taichi_rail.records import Records

    problem, s0 = request.param
    model, dt, profiles, state0 = bench_mesh._setup(problem, R, s0 + STEPS, seed=5)
    state0.step = s0
    st = state0.copy()
    reference.advance(model, "rk4", st, Records.empty(R, model.n_w, n_track=model.n_track_stats),
                      profiles, steps=STEPS, dt=dt)
    return model, dt, profiles, state0, st


@pytest.mark.parametrize("name", ["numba", "jax"])
def test_peer_agrees_with_reference(case, name: str) -> None:
    pytest.importorskip(name)
    model, dt, profiles, state0, ref = case
    mod = bench_mesh.peer_module(name)
    assert mod.unavailable() is None
    y0 = state0.y.copy()
    P, seconds = mod.run(model, state0, profiles, STEPS, dt)
    assert P.shape == (R, model.n_w) and seconds > 0.0
    assert np.array_equal(state0.y, y0)  # the peer advances copies
    # the forces moved: the check compares something that was integrated
    static = np.max(model.static_loads)
    assert np.max(np.abs(ref.force - state0.force)) / static > 1e-4
    err = np.max(np.abs(P - ref.force)) / static
    assert err < bench_mesh.CHECK_TOLERANCE, err
    # the whole state: the track part relative to its change over the steps, all of it
    # relative to its size
    y, v, P2, _ = mod.advance(model, state0, profiles, STEPS, dt)
    assert np.array_equal(P2, P)
    nv = model.n_v
    for got, want, start in ((y, ref.y, state0.y), (v, ref.v, state0.v)):
        change = np.max(np.abs(want[:, nv:] - start[:, nv:]))
        assert change > 0.0
        assert np.max(np.abs(got[:, nv:] - want[:, nv:])) <= 1e-8 * change
        assert np.max(np.abs(got - want)) <= 1e-8 * np.max(np.abs(want))


@pytest.mark.parametrize("name", ["numba", "jax"])
def test_peer_lift_off_damping_and_hung_sleepers(name: str) -> None:
    """The code paths the benchmark problems leave idle: lift-off, a damped mesh and
    per-realisation ballast factors (hung sleepers), from a state off equilibrium so that
    some pads and ballast elements lift off."""
    import dataclasses

    from taichi_rail import reference
    from taichi_rail.records import Records

    pytest.importorskip(name)
    model, dt, profiles, st0 = bench_mesh._setup("fe-discrete", R, STEPS, seed=5)
    mesh = dataclasses.replace(model.mesh, lift_off=True, C=1e-5 * model.mesh.K)
    model = dataclasses.replace(model, mesh=mesh)
    scale = np.ones((R, mesh.n_s))
    scale[:, 30:34] = 0.0
    scale[1, 20:40] = 0.3
    st0.support = scale
    nv = model.n_v
    st0.y[:, nv:] *= 1.5
    st0.y[:, nv + mesh.support_dofs[50:54, 1]] = -1e-4  # sleepers lifted off the ballast
    pad, bal = mesh.support_forces(st0.y[:, nv:], st0.v[:, nv:], scale)
    assert np.any(pad[scale > 0] == 0.0) and np.any(bal[scale > 0] == 0.0)  # lifted off
    ref = st0.copy()
    reference.advance(model, "rk4", ref, Records.empty(R, model.n_w, n_track=model.n_track_stats),
                      profiles, steps=STEPS, dt=dt)
    y, _, P, _ = bench_mesh.peer_module(name).advance(model, st0, profiles, STEPS, dt)
    static = np.max(model.static_loads)
    assert np.max(np.abs(P - ref.force)) / static < bench_mesh.CHECK_TOLERANCE
    assert np.max(np.abs(y - ref.y)) <= 1e-8 * np.max(np.abs(ref.y - st0.y))


def test_format_results_shows_a_failed_peer_without_a_rate() -> None:
    row = {"problem": "fe-discrete", "n_v": 4, "n_t": 352,
           "taichi_realisation_steps_per_s": 3e4, "numpy_realisation_steps_per_s": 3e3,
           "ratio_ours_over_numpy": 10.0, "flops_per_step": 66806,
           "flop_bound_fraction": 0.01, "scalar_bound_fraction": 0.1, "first_call_s": 1.0,
           "check_max_rel_error": 1e-15,
           "numba_status": "check failed", "numba_realisation_steps_per_s": None,
           "ratio_ours_over_numba": None, "numba_first_call_s": 4.0,
           "numba_check_max_rel_error": 1e-3,
           "jax_status": "jax is not installed", "jax_realisation_steps_per_s": None,
           "ratio_ours_over_jax": None, "jax_first_call_s": None,
           "jax_check_max_rel_error": None}
    table = bench_mesh.format_results([row])
    assert "check failed" in table and "jax is not installed" in table
    assert "ours/numba" in table and "ours/jax" in table
