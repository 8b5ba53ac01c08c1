"""The Taichi ensemble kernel against the numpy reference, segmenting and the smooth track."""

from __future__ import annotations

import numpy as np
import pytest

from taichi_rail import (
    HertzContact,
    System,
    TrigSeries,
    assemble,
    kernels,
    make_psd,
    reference,
    vehicle_preset,
)
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.integrators import stable_dt
from taichi_rail.records import COUNT, LOSS, MAX, MIN, SUM, SUMSQ, UPCROSS, Records
from taichi_rail.tracks import DiscreteMassTrack, RigidTrack

PRESETS = ["loco-2dof", "coach-2dof", "flat-wagon", "bogie-ch5", "bogie-ch6", "class-181",
           "mark3-coach"]
TRACKS = {"rigid": RigidTrack(), "masses": DiscreteMassTrack()}


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def _setup(preset, track, *, linear=False, integrator="rk4", steps=10_000, R=4,
           track_class=1, speed=40.0, seed=0):
    """A case with random fra-fryba profiles (class 1: the roughest, so that the nonlinear
    law is exercised), its model, dt, profiles and initial state."""
    system = System(vehicle_preset(preset), track, HertzContact(linear=linear), speed)
    model = build_model(system)
    dt = stable_dt(assemble(system), integrator)
    psd = make_psd("fra-fryba", track_class)
    series = TrigSeries.from_psd(psd, 500)
    dx, _ = series.fft_grid_step(0.3)
    x0 = 2 * dx - model.wheel_x.min()
    n_points = int((x0 + speed * dt * steps) / dx) + 4
    phases = series.phases(np.random.default_rng(seed), R)
    _, values = series.evaluate_grid(n_points, dx * (1 + 1e-12), phases)
    grid = ProfileGrid(np.ascontiguousarray(values), dx, x0)
    xi0 = grid.at(np.broadcast_to(x0 + model.wheel_x, (R, model.n_w)).copy())
    return model, dt, grid, EnsembleState.at_rest(model, xi0)


def _records(R, model, steps, level=2000.0):
    return Records.empty(R, model.n_w, histories=2, n_hist=steps // 50, every=50, level=level,
                         record_from=steps // 3)


def _compare(model, integrator, dt, grid, state, steps):
    R = state.y.shape[0]
    s_ref, s_ti = state.copy(), state.copy()
    r_ref, r_ti = _records(R, model, steps), _records(R, model, steps)
    reference.advance(model, integrator, s_ref, r_ref, grid, steps=steps, dt=dt)
    kernels.advance(model, integrator, s_ti, r_ti, grid, steps=steps, dt=dt)
    assert s_ti.step == s_ref.step == steps
    # rel 1e-9: the two differ only by floating-point contraction/ordering (~1e-16 per op),
    # carried through 1e4 steps of a damped, stable system.
    scale = np.max(np.abs(s_ref.y))
    np.testing.assert_allclose(s_ti.y, s_ref.y, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(s_ti.v, s_ref.v, rtol=0, atol=1e-9 * np.max(np.abs(s_ref.v)))
    # SUM (column 1) is a sum of +-dP that cancels: compare it to the scale of sum |dP|
    # (<= sqrt(count * sumsq)); every other column to rel 1e-9
    cols = [q for q in range(r_ref.stats.shape[-1]) if q != SUM]
    np.testing.assert_allclose(r_ti.stats[..., cols], r_ref.stats[..., cols], rtol=1e-9)
    scale_sum = np.sqrt(r_ref.stats[..., COUNT] * r_ref.stats[..., SUMSQ])
    assert np.all(np.abs(r_ti.stats[..., SUM] - r_ref.stats[..., SUM]) <= 1e-9 * scale_sum)
    np.testing.assert_allclose(r_ti.history, r_ref.history, rtol=1e-9)
    return r_ref


@pytest.mark.parametrize("track", list(TRACKS))
@pytest.mark.parametrize("preset", PRESETS)
def test_kernel_matches_reference_rk4(preset, track):
    steps = 10_000
    model, dt, grid, state = _setup(preset, TRACKS[track], steps=steps)
    rec = _compare(model, "rk4", dt, grid, state, steps)
    # the profile actually moved the forces (a test of a still system would pass trivially)
    assert np.all(np.sqrt(rec.stats[..., SUMSQ] / rec.stats[..., COUNT]) > 1e-4
                  * model.static_loads)


@pytest.mark.parametrize(("preset", "track", "linear"),
                         [("flat-wagon", "masses", False), ("class-181", "rigid", True),
                          ("loco-2dof", "masses", True)])
def test_kernel_matches_reference_zhai(preset, track, linear):
    steps = 10_000
    model, dt, grid, state = _setup(preset, TRACKS[track], linear=linear, integrator="zhai",
                                    steps=steps)
    _compare(model, "zhai", dt, grid, state, steps)


@pytest.mark.parametrize(("preset", "track", "linear"),
                         [("bogie-ch6", "masses", False), ("class-181", "rigid", True),
                          ("coach-2dof", "masses", True)])
def test_kernel_matches_reference_newmark(preset, track, linear):
    """The implicit step at the explicit step (the same events as RK4's run), banded
    tracks and the rigid one; Newton converged per realisation in both."""
    steps = 4000
    model, dt, grid, state = _setup(preset, TRACKS[track], linear=linear, steps=steps)
    _compare(model, "newmark", dt, grid, state, steps)


def test_kernel_matches_reference_with_loss_of_contact():
    # a very rough profile (class 1 scaled x 300) lifts the wheels off: the max(delta, 0)
    # branch, the loss-of-contact time and the up-crossings are compared too
    model, dt, grid, state = _setup("coach-2dof", TRACKS["masses"], steps=4000, speed=60.0)
    grid = ProfileGrid(grid.values * 300.0, grid.dx, grid.x0)
    xi0 = grid.at(np.broadcast_to(grid.x0 + model.wheel_x, (4, model.n_w)).copy())
    state = EnsembleState.at_rest(model, xi0)
    rec = _compare(model, "rk4", dt, grid, state, 4000)
    assert np.all(rec.stats[..., LOSS] > 0) and np.all(rec.stats[..., UPCROSS] > 0)


@pytest.mark.parametrize("integrator", ["rk4", "zhai"])
def test_segments_do_not_change_results(integrator):
    steps = 3000
    model, dt, grid, state = _setup("flat-wagon", TRACKS["masses"], integrator=integrator,
                                    steps=steps)
    one, seg = state.copy(), state.copy()
    r_one, r_seg = _records(4, model, steps), _records(4, model, steps)
    kernels.advance(model, integrator, one, r_one, grid, steps=steps, dt=dt)
    for n in (1, 999, 1000, 1000):
        kernels.advance(model, integrator, seg, r_seg, grid, steps=n, dt=dt)
    # bitwise: a segment boundary stores and reloads the same float64 state
    assert np.array_equal(one.y, seg.y) and np.array_equal(one.v, seg.v)
    assert np.array_equal(r_one.stats, r_seg.stats)
    assert np.array_equal(r_one.history, r_seg.history, equal_nan=True)


@pytest.mark.parametrize("track", list(TRACKS))
@pytest.mark.parametrize("preset", PRESETS)
def test_smooth_track_keeps_the_static_load(preset, track):
    system = System(vehicle_preset(preset), TRACKS[track], HertzContact(), 40.0)
    model = build_model(system)
    dt = stable_dt(assemble(system), "rk4")
    R, steps = 2, 5000
    grid = ProfileGrid(np.zeros((R, 6)), 1e4, 2e4)
    state = EnsembleState.at_rest(model, np.zeros((R, model.n_w)))
    rec = Records.empty(R, model.n_w, histories=R, n_hist=steps, every=1, record_from=0)
    kernels.advance(model, "rk4", state, rec, grid, steps=steps, dt=dt)
    Ps = model.static_loads
    # rel 1e-9: the equilibrium is solved to ~1e-12 (Newton on the accelerations); a start
    # transient would show as a deviation of order 1e-3 or more.
    np.testing.assert_allclose(rec.history, np.broadcast_to(Ps, rec.history.shape), rtol=1e-9)
    np.testing.assert_allclose(rec.stats[..., MAX], np.broadcast_to(Ps, (R, model.n_w)),
                               rtol=1e-9)
    np.testing.assert_allclose(rec.stats[..., MIN], np.broadcast_to(Ps, (R, model.n_w)),
                               rtol=1e-9)
    # the static loads are those of the vehicle statics (docs/model.md §4 table values)
    np.testing.assert_allclose(Ps, assemble(system).static_loads, rtol=1e-12)


def test_kernel_refuses_mismatched_arrays():
    model, dt, grid, state = _setup("loco-2dof", TRACKS["rigid"], steps=10, R=2)
    with pytest.raises(ValueError, match="same realisations"):
        kernels.advance(model, "rk4", state, Records.empty(3, model.n_w), grid, steps=1, dt=dt)


@pytest.mark.parametrize(("preset", "track", "wavelength", "speed", "duration"),
                         [("flat-wagon", "masses", 20.0, 40.0, 40.0),
                          ("bogie-ch6", "masses", 3.0, 30.0, 15.0),
                          ("flat-wagon", "rigid", 2.0, 40.0, 40.0)])
def test_harmonic_steady_state_matches_the_frequency_domain(preset, track, wavelength, speed,
                                                            duration):
    """A cosine profile through the kernel (linearised Hertz) gives, after the transient has
    decayed (slowest mode decays by > e^-40 over ``duration``), the contact force
    ``Re(H_P a e^{i Omega x0} e^{i omega t})`` of the frequency domain of the same matrices."""
    from analysis.frequency import frequency_response

    system = System(vehicle_preset(preset), TRACKS[track], HertzContact(linear=True), speed)
    model = build_model(system)
    lin = assemble(system)
    # A quarter of the auto step: below the wheel-on-Hertz resonance the contact force is the
    # small difference k_H (z_w - xi), so its relative error is (omega_n/omega)² times that
    # of z_w; at the auto step and 20 Hz that is 3.6 % (flat wagon, rigid), at a quarter 2e-4.
    dt = 0.25 * stable_dt(lin, "rk4")
    steps = int(duration / dt)
    Om, amp = 2 * np.pi / wavelength, 1e-4
    dx = wavelength / 64
    x0 = 2 * dx - model.wheel_x.min()
    xg = np.arange(int((x0 + speed * dt * steps) / dx) + 4) * dx
    grid = ProfileGrid(np.ascontiguousarray(amp * np.cos(Om * xg)[None]), dx, x0)
    state = EnsembleState.at_rest(model, grid.at((x0 + model.wheel_x)[None]))
    every = 5
    rec = Records.empty(1, model.n_w, histories=1, n_hist=steps // every, every=every)
    kernels.advance(model, "rk4", state, rec, grid, steps=steps, dt=dt)
    t = (np.arange(steps // every) + 1) * every * dt
    last = t > duration - 20 * wavelength / speed  # the last 20 periods
    H = frequency_response(lin, system.track, np.array([Om])).contact_force[0]
    w = Om * speed
    basis = np.stack([np.cos(w * t[last]), -np.sin(w * t[last])], axis=1)
    for j in range(model.n_w):
        dP = rec.history[0, last, j] - model.static_loads[j]
        (re, im), *_ = np.linalg.lstsq(basis, dP, rcond=None)
        expected = H[j] * amp * np.exp(1j * Om * x0)
        # 2e-3: Catmull-Rom at 64 points per wavelength errs by < 2e-5 of the amplitude, the
        # time-step error above is <= 2e-4 and the fit over 20 whole periods leaks < 1e-4.
        assert abs(complex(re, im) - expected) < 2e-3 * abs(expected), (j, re, im, expected)


@pytest.mark.parametrize("impl", [kernels.advance, reference.advance],
                         ids=["kernel", "reference"])
def test_a_profile_too_short_for_the_run_is_refused(impl):
    model, dt, grid, state = _setup("flat-wagon", TRACKS["masses"], steps=100, R=2)
    with pytest.raises(ValueError, match="does not cover"):
        impl(model, "rk4", state, Records.empty(2, model.n_w), grid, steps=100_000, dt=dt)
