"""The quasi-infinite FD beam (``beam-fd``, thesis Ch. 5) in the time domain: the same
ensemble kernel as the other co-moving tracks (banded hook, track state in per-realisation
arrays), against the numpy reference, the steady moving-load solution of its own matrices,
the closed form of the damped infinite beam and the frequency domain."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from analysis.frequency import predict
from analysis.receptance import steady_moving_load_deflection
from ensembles import runner
from ensembles.spec import load_campaign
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
from taichi_rail.band_storage import from_band
from taichi_rail.co_moving_model import (
    EnsembleState,
    ProfileGrid,
    build_model,
    static_equilibrium,
)
from taichi_rail.integrators import max_frequency, spectral_radius, stable_dt
from taichi_rail.records import COUNT, RAIL_MAX, SUM, SUMSQ, Records
from taichi_rail.tracks import BeamFDTrack
from taichi_rail.vehicles import GRAVITY, Vehicle, Wheelset

BEAM = BeamFDTrack()
C_H = 93.0e9  # bogie-ch5's Hertz constant (docs/model.md §4)
LOAD = 100e3


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def _bogie(speed, *, linear=False, preload=None):
    veh = vehicle_preset("bogie-ch5") if preload is None else vehicle_preset(
        "bogie-ch5", preload=preload)
    return System(veh, BEAM, HertzContact(linear=linear, c_H=C_H), speed)


def _forces(spacing=None):
    """Wheelsets only (no bodies, no suspension): each presses on the rail with its weight
    ``LOAD`` [N] (a constant force once the wheel-on-track transient has decayed)."""
    wheels = [Wheelset("w0", LOAD / GRAVITY, 0.0)]
    if spacing is not None:
        wheels.append(Wheelset("w1", LOAD / GRAVITY, -spacing))
    return Vehicle(name="forces", bodies=(), wheelsets=tuple(wheels), suspensions=())


def _rough(model, speed, dt, steps, R, *, scale=1.0, track_class=1, seed=0):
    """Random fra-fryba profiles covering ``steps`` steps, and the static start on them."""
    series = TrigSeries.from_psd(make_psd("fra-fryba", track_class), 500)
    dx, _ = series.fft_grid_step(0.3)
    x0 = 2 * dx - model.wheel_x.min()
    n_points = int((x0 + speed * dt * steps) / dx) + 4
    phases = series.phases(np.random.default_rng(seed), R)
    _, values = series.evaluate_grid(n_points, dx * (1 + 1e-12), phases)
    grid = ProfileGrid(np.ascontiguousarray(scale * values), dx, x0)
    xi0 = grid.at(np.broadcast_to(x0 + model.wheel_x, (R, model.n_w)).copy())
    return grid, EnsembleState.at_rest(model, xi0)


def _smooth(R):
    return ProfileGrid(np.zeros((R, 6)), 1e6, 2e6)


def test_the_beam_is_a_banded_co_moving_track():
    system = _bogie(40.0)
    model = build_model(system)
    mats = assemble(system).track
    m = np.diag(mats.M)
    assert (model.n_t, model.band) == (201, 2)
    # banded storage holds M^-1 K and M^-1 C exactly, convective (non-symmetric) terms too
    np.testing.assert_array_equal(from_band(model.track_K), mats.K / m[:, None])
    np.testing.assert_array_equal(from_band(model.track_C), mats.C / m[:, None])
    assert not np.allclose(mats.K, mats.K.T) and not np.allclose(mats.C, mats.C.T)
    # wheel 0 on a node, wheel 1 (2.47 m behind, h = 0.1 m) between two: weights of S
    S = mats.contact_matrix
    for j in range(2):
        idx, w = model.contact_index[j] - model.n_v, model.contact_weight[j]
        dense = np.zeros(model.n_t)
        np.add.at(dense, idx, w)
        np.testing.assert_array_equal(dense, S[:, j])
        np.testing.assert_allclose(model.contact_load[j], w / m[idx], rtol=1e-15)
    assert model.contact_weight[1] == pytest.approx([0.7, 0.3], rel=1e-9)


@pytest.mark.parametrize(("integrator", "linear", "scale"),
                         [("rk4", False, 30.0), ("rk4", True, 1.0), ("zhai", False, 30.0),
                          ("newmark", False, 30.0), ("newmark", True, 1.0)])
def test_kernel_matches_reference_on_the_beam(integrator, linear, scale):
    # fra-fryba class 1 scaled x 30: sigma_P 2-70 % of the static load, so the nonlinear law
    # and the beam's bowl move a lot; 2500 steps = 45 ms, the beam's wave transit time of 8 m
    system = _bogie(40.0, linear=linear)
    model = build_model(system)
    # the implicit step has no stability bound: it runs at RK4's step (the same events)
    dt = stable_dt(assemble(system), "rk4" if integrator == "newmark" else integrator)
    steps, R = 2500, 3
    grid, state = _rough(model, 40.0, dt, steps, R, scale=scale)
    ref, ti = state.copy(), state.copy()
    r_ref = Records.empty(R, model.n_w, histories=2, n_hist=steps // 25, every=25,
                          level=2000.0, record_from=steps // 4)
    r_ti = Records.empty(R, model.n_w, histories=2, n_hist=steps // 25, every=25,
                         level=2000.0, record_from=steps // 4)
    reference.advance(model, integrator, ref, r_ref, grid, steps=steps, dt=dt)
    kernels.advance(model, integrator, ti, r_ti, grid, steps=steps, dt=dt)
    # round-off (1e-9 relative, as for the other tracks): the two differ only in
    # floating-point contraction of the same formulas
    np.testing.assert_allclose(ti.y, ref.y, rtol=0, atol=1e-9 * np.max(np.abs(ref.y)))
    np.testing.assert_allclose(ti.v, ref.v, rtol=0, atol=1e-9 * np.max(np.abs(ref.v)))
    cols = [q for q in range(r_ref.stats.shape[-1]) if q != SUM]
    np.testing.assert_allclose(r_ti.stats[..., cols], r_ref.stats[..., cols], rtol=1e-9)
    scale_sum = np.sqrt(r_ref.stats[..., COUNT] * r_ref.stats[..., SUMSQ])
    assert np.all(np.abs(r_ti.stats[..., SUM] - r_ref.stats[..., SUM]) <= 1e-9 * scale_sum)
    np.testing.assert_allclose(r_ti.history, r_ref.history, rtol=1e-9)
    rms = np.sqrt(r_ref.stats[..., SUMSQ] / r_ref.stats[..., COUNT])
    assert np.all(rms > (5e-3 if scale > 1 else 1e-4) * model.static_loads)  # forces moved


def test_segments_do_not_change_beam_results():
    system = _bogie(30.0)
    model = build_model(system)
    dt = stable_dt(assemble(system), "rk4")
    grid, state = _rough(model, 30.0, dt, 1500, 2, scale=30.0)
    one, seg = state.copy(), state.copy()
    r_one, r_seg = Records.empty(2, 2), Records.empty(2, 2)
    kernels.advance(model, "rk4", one, r_one, grid, steps=1500, dt=dt)
    for n in (1, 499, 1000):
        kernels.advance(model, "rk4", seg, r_seg, grid, steps=n, dt=dt)
    assert np.array_equal(one.y, seg.y) and np.array_equal(one.v, seg.v)
    assert np.array_equal(r_one.stats, r_seg.stats)


def test_auto_dt_of_the_beam():
    """omega_max of bogie-ch5 on the default beam is the shortest FD wave,
    ~ sqrt(16 EI / (mu h^4)) = 7.78e4 rad/s (12.4 kHz); RK4's auto step 0.5 x 2.785 /
    omega_max = 1.79e-5 s is stable for the damped, gyroscopic, non-symmetric system."""
    h = BEAM.spacing
    estimate = math.sqrt(16 * BEAM.EI / (BEAM.mu * h**4) + BEAM.kappa / BEAM.mu)
    for speed in (20.0, 120.0):
        lin = assemble(_bogie(speed))
        w = max_frequency(lin)
        # 0.1 %: the end rows and the Hertz springs move the top of the spectrum a little
        assert w == pytest.approx(estimate, rel=1e-3), w
        for integrator in ("rk4", "zhai"):
            dt = stable_dt(lin, integrator)
            assert spectral_radius(lin, integrator, dt) <= 1.0 + 1e-12
        assert stable_dt(lin, "rk4") == pytest.approx(0.5 * 2.785 / w, rel=1e-12)
    # the bound is real: twice the RK4 limit is unstable
    lin = assemble(_bogie(40.0))
    assert spectral_radius(lin, "rk4", 2.0 * 2.785 / max_frequency(lin)) > 1.0


@pytest.mark.parametrize(("speed", "preload"), [(20.0, None), (60.0, 0.0)])
def test_smooth_track_stays_at_the_steady_moving_load_solution(speed, preload):
    """The static start is the steady state of the convected beam: ``K(c) u = S P_s + f_g``
    solved here from the track matrices (dense, independent of the Newton start); after
    3000 steps (54 ms, the bowl's waves have crossed the beam) nothing has moved."""
    system = _bogie(speed, preload=preload)
    model = build_model(system)
    lin = assemble(system)
    dt = stable_dt(lin, "rk4")
    R, steps = 2, 3000
    state = EnsembleState.at_rest(model, np.zeros((R, model.n_w)))
    rec = Records.empty(R, model.n_w, histories=R, n_hist=steps // 10, every=10)
    kernels.advance(model, "rk4", state, rec, _smooth(R), steps=steps, dt=dt)
    Ps = lin.static_loads
    np.testing.assert_allclose(rec.history, np.broadcast_to(Ps, rec.history.shape), rtol=1e-9)
    mats = lin.track
    f_g = BEAM.static_stiffness() @ np.full(BEAM.nodes, BEAM.mu * GRAVITY / BEAM.kappa)
    u = np.linalg.solve(mats.K, mats.contact_matrix @ Ps + f_g)
    # 1e-9 of the peak: the state is the steady solution to round-off (cond(K) ~ 1e5)
    np.testing.assert_allclose(state.y[:, model.n_v:], np.broadcast_to(u, (R, model.n_t)),
                               rtol=0, atol=1e-9 * u.max())
    rail = mats.contact_matrix.T @ u
    np.testing.assert_allclose(rec.stats[..., RAIL_MAX], np.broadcast_to(rail, (R, 2)),
                               rtol=1e-9)
    # the own weight alone is the uniform offset mu g / kappa: far from the wheels the bowl
    # has decayed to e^{-lambda 7 m} ~ 2e-4 of its peak
    offset = BEAM.mu * GRAVITY / BEAM.kappa
    assert abs(u[0] - offset) < 1e-3 * u.max() and abs(u[-1] - offset) < 1e-3 * u.max()


@pytest.mark.parametrize("speed", [20.0, 60.0, 120.0])
def test_moving_constant_force_in_the_time_domain(speed):
    """A 100 kN wheelset (no suspension) starts on the beam's symmetric static bowl (speed
    0) and runs at ``speed`` for 1.2 s: the wheel-on-track transient (the 10.2 t wheel
    bouncing on the beam, 12.4 Hz, decay rate 6.6 /s: e^{-7.9} by then) leaves the steady
    state of the moving load.
    Against the FD steady solution: 1e-4 of the peak (what is left of the transient);
    against the damped infinite beam's closed form (wavenumber integral by residues): 0.5 %
    of the peak over the whole beam, the FD error of h = 0.1 m (0.37-0.40 % measured)."""
    veh = _forces()
    rest = build_model(System(veh, BEAM, HertzContact(linear=True), 1e-3))
    system = System(veh, BEAM, HertzContact(linear=True), speed)
    model = build_model(system)
    dt = stable_dt(assemble(system), "rk4")
    state = EnsembleState.at_rest(rest, np.zeros((1, 1)))
    x = BEAM.node_positions(model.wheel_x)
    u0 = state.y[0, model.n_v:].copy()
    steps = int(1.2 / dt)
    kernels.advance(model, "rk4", state, Records.empty(1, 1), _smooth(1), steps=steps, dt=dt)
    u = state.y[0, model.n_v:]
    steady = static_equilibrium(model, np.zeros((1, 1)))[0, model.n_v:]
    offset = BEAM.mu * GRAVITY / BEAM.kappa
    closed = steady_moving_load_deflection(x, load=LOAD, speed=speed, EI=BEAM.EI, mu=BEAM.mu,
                                           kappa=BEAM.kappa, gamma=BEAM.gamma) + offset
    peak = closed.max()
    assert np.max(np.abs(u0 - closed)) > 0.01 * peak  # the start was not the answer
    assert np.max(np.abs(u - steady)) < 1e-4 * peak
    assert np.max(np.abs(u - closed)) < 5e-3 * peak
    assert state.force[0, 0] == pytest.approx(LOAD, rel=1e-3)


def test_two_moving_forces_superpose():
    """Two 100 kN wheelsets 3 m apart at 60 m/s (both on nodes): the time-domain steady state
    equals the sum of the two single-load closed forms within the FD error (0.5 % of the
    peak), and exactly (round-off) the sum of the FD responses to each load alone on the
    same grid (the model is linear in the loads)."""
    speed = 60.0
    veh = _forces(spacing=3.0)
    rest = build_model(System(veh, BEAM, HertzContact(linear=True), 1e-3))
    system = System(veh, BEAM, HertzContact(linear=True), speed)
    model = build_model(system)
    lin = assemble(system)
    dt = stable_dt(lin, "rk4")
    state = EnsembleState.at_rest(rest, np.zeros((1, 2)))
    kernels.advance(model, "rk4", state, Records.empty(1, 2), _smooth(1), steps=int(1.2 / dt),
                    dt=dt)
    u = state.y[0, model.n_v:]
    x = BEAM.node_positions(model.wheel_x)
    offset = BEAM.mu * GRAVITY / BEAM.kappa
    kw = dict(load=LOAD, speed=speed, EI=BEAM.EI, mu=BEAM.mu, kappa=BEAM.kappa,
              gamma=BEAM.gamma)
    closed = (steady_moving_load_deflection(x, **kw)
              + steady_moving_load_deflection(x + 3.0, **kw) + offset)
    assert np.max(np.abs(u - closed)) < 5e-3 * closed.max()
    S = lin.track.contact_matrix
    single = [np.linalg.solve(lin.track.K, S[:, j] * LOAD) for j in range(2)]
    f_g = BEAM.static_stiffness() @ np.full(BEAM.nodes, offset)
    both = np.linalg.solve(lin.track.K, f_g) + single[0] + single[1]
    assert np.max(np.abs(u - both)) < 1e-4 * closed.max()  # transient left after 1.2 s
    assert np.array_equal(np.count_nonzero(S, axis=0), [1, 1])


def _mc_case(speed, size, distance, warmup):
    text = f"""
[campaign]
name = "beam-mc"
seed = 11
[vehicle]
preset = "bogie-ch5"
[track]
model = "beam-fd"
[contact]
model = "hertz-linear"
c_H = 93.0e9
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = {speed}
distance = {distance}
warmup = {warmup}
[ensemble]
size = {size}
chunk = {size}
[record]
histories = 1
every = 1000
"""
    return load_campaign(text).cases[0]


def _mc_check(speed, size, distance, warmup):
    """Pooled sigma_P of the linearised-Hertz Monte Carlo against the prediction with the
    infinite beam's receptance and with the FD matrices' own receptance; returns both
    z-scores per wheel (z of the mean per-realisation mean square about P_s, unbiased for
    m0 whatever the window)."""
    case = _mc_case(speed, size, distance, warmup)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="case .* recording window")
        res = runner.run_case(case, 11)
    out = runner.case_json(res)
    assert res.unstable.sum() == 0
    fd = predict(case.system, case.psd, receptance="matrices")
    ms = res.summaries["rms"] ** 2  # (R, n_w)
    se = ms.std(axis=0, ddof=1) / math.sqrt(ms.shape[0])
    m0_inf = np.array([w["predicted"]["m0"] for w in out["wheels"]])
    m0_fd = np.array([w.m0 for w in fd.wheels])
    z_inf, z_fd = (ms.mean(axis=0) - m0_inf) / se, (ms.mean(axis=0) - m0_fd) / se
    print(f"c = {speed} m/s, R = {size}, window {distance - warmup} m: sigma_P MC "
          f"{[w['std']['estimate'] for w in out['wheels']]}, CI "
          f"{[w['std']['ci95'] for w in out['wheels']]}, infinite {np.sqrt(m0_inf)}, FD "
          f"{np.sqrt(m0_fd)}, FD/infinite - 1 = {np.sqrt(m0_fd / m0_inf) - 1}, z_inf {z_inf}, "
          f"z_fd {z_fd}, timing {res.timing}")
    # the model error of the 20 m FD beam on sigma_P is far below the sampling error
    np.testing.assert_allclose(m0_fd, m0_inf, rtol=2e-3)
    assert np.all(np.abs(z_inf) < 3.0) and np.all(np.abs(z_fd) < 3.0), (z_inf, z_fd)
    return out, z_inf, z_fd


def test_linearised_monte_carlo_on_the_beam_quick():
    """CI-sized version of the slow test below: 40 m/s, 8 realisations, 100 m window after
    120 m (3 s: the slowest bogie mode, pitch at 8.1 Hz with damping ratio 0.021, decays by
    e^{-3.3}). The CI of sigma_P is about +-10 %: a smoke test of the statistics path; the
    output contract is checked on the same run."""
    out, _, _ = _mc_check(40.0, 8, 220.0, 120.0)
    rd = out["outputs"]["rail_displacement_max"]
    assert set(rd) == {"mean", "mean_ci95", "std", "q05", "q50", "q95", "max"}
    # the rail under the wheels: static bowl ~3.4 mm (bogie-ch5 226 kN per wheel on
    # kappa 4e7 N/m², lambda 1.22 /m: P lambda / 2 kappa = 3.45 mm) plus a little
    assert 3.0e-3 < rd["q05"] <= rd["q50"] <= rd["q95"] <= rd["max"] < 4.0e-3


@pytest.mark.parametrize(("speed", "size"), [(20.0, 48), (40.0, 48)])
def test_linearised_monte_carlo_on_the_beam(speed, size):
    """bogie-ch5 on beam-fd, fra-fryba class 4, linearised Hertz: 48 realisations, a 200 m
    window after 3 s of warm-up (60 m at 20 m/s, 120 m at 40 m/s; the pitch mode's transient
    decays by e^{-3.3}, its variance by e^{-6.6}). The per-realisation mean squares scatter
    by ~22 %, so sigma_P's 95 % CI is about +-3 % and |z| < 3 tests the whole chain (beam
    matrices, convective terms, contact interpolation, excitation delay) to ~5 %. The FD
    matrices' own receptance gives sigma_P within 0.02 % of the infinite beam's, so the two
    z-scores differ by far less than the sampling error: FD model error and sampling error
    are separated. The default method (the implicit step, 1.46e-4 s): 8 s on 2 cores (7 min
    with RK4 at its stability step, when this test was kept out of CI); measured z 0.80 /
    0.76 at 20 m/s and -0.59 / -0.58 at 40 m/s."""
    warmup = 3.0 * speed
    _mc_check(speed, size, warmup + 200.0, warmup)
