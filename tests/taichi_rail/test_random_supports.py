"""Random fe-discrete supports (docs/model.md §6 "Random supports"): the field
generator against its formulas, the kernel against the numpy reference with pad factors, and
hung sleepers on a moving window against the fixed mesh."""

import math
from dataclasses import replace

import numpy as np
import pytest

from taichi_rail import fixed_mesh_model, kernels, reference
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid
from taichi_rail.contact import HertzContact
from taichi_rail.records import Records
from taichi_rail.support_field import (
    SupportVariability,
    correlated_normals,
    lognormal_field,
    lognormal_parameters,
)
from taichi_rail.system import System
from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
from taichi_rail.vehicles import vehicle_preset

SPEED, DT = 40.0, 3.0e-5  # as tests/taichi_rail/test_moving_window.py
STATIC = 149034.5  # bogie-ch6 static wheel load [N]


def _se_std(x: np.ndarray) -> float:
    """Standard error of the sample standard deviation of ``x`` (N,) from its fourth central
    moment (delta method: Var(s²) ≈ (m4 − s⁴) / N, SE(s) = SE(s²) / 2s)."""
    d = x - x.mean()
    s2, m4 = np.mean(d**2), np.mean(d**4)
    return math.sqrt((m4 - s2**2) / x.size) / (2.0 * math.sqrt(s2))


def test_field_statistics_match_the_formulas():
    """20 000 independent realisations of sleepers 10 and 11 (far from the AR(1) start, which
    is stationary anyway) with cov 0.3 and correlation length 2 sleepers: mean factor 1,
    coefficient of variation 0.3, lag-1 correlation of the Gaussian field exp(-1/2) and of
    the factors (exp(σ² ρ) − 1) / (exp(σ²) − 1), each within 4 standard errors (normal
    theory: SE of a mean s/√N, of a correlation (1 − r²)/√N, of a standard deviation from
    the fourth moment): a false failure 1 in 16 000 per check."""
    N, cov, ell = 20000, 0.3, 2.0
    rngs = np.random.default_rng(5).spawn(N)
    f = np.array([lognormal_field(r, 12, cov, ell)[10:12] for r in rngs])
    g = np.array([correlated_normals(r, 12, ell)[10:12]
                  for r in np.random.default_rng(6).spawn(N)])
    x = f[:, 0]
    assert abs(x.mean() - 1.0) < 4 * x.std() / math.sqrt(N)
    assert abs(x.std() / x.mean() - cov) < 4 * _se_std(x) / x.mean() + 4 * cov * x.std() / (
        x.mean() * math.sqrt(N))
    rho = math.exp(-1.0 / ell)
    r_g = np.corrcoef(g[:, 0], g[:, 1])[0, 1]
    assert abs(r_g - rho) < 4 * (1 - rho**2) / math.sqrt(N)
    _, s = lognormal_parameters(cov)
    rho_f = math.expm1(s * s * rho) / math.expm1(s * s)
    r_f = np.corrcoef(f[:, 0], f[:, 1])[0, 1]
    assert abs(r_f - rho_f) < 4 * (1 - rho_f**2) / math.sqrt(N)
    assert abs(np.std(g[:, 0]) - 1.0) < 4 * _se_std(g[:, 0])


def test_draws_are_exact_and_independent_of_what_varies():
    """cov 0 gives factors of exactly 1.0; switching the pad field on changes no ballast
    factor and no hung sleeper (every draw consumes the same numbers); the hung fraction of
    70 x 2000 sleepers at p = 0.05 is within 4 binomial standard errors."""
    def draw(var, seed=1, n=70):
        return var.draw(np.random.default_rng(seed), n, 0.6)

    b, p, off = draw(SupportVariability())
    assert np.all(b == 1.0) and np.all(p == 1.0) and off == 0.0
    b1, p1, _ = draw(SupportVariability(ballast_cov=0.2, hung_probability=0.1))
    b2, p2, _ = draw(SupportVariability(ballast_cov=0.2, hung_probability=0.1, pad_cov=0.4))
    assert np.array_equal(b1, b2) and np.all(p1 == 1.0) and not np.all(p2 == 1.0)
    hung = np.array([draw(SupportVariability(hung_probability=0.05), s)[0] == 0.0
                     for s in range(2000)])
    n = hung.size
    assert abs(hung.mean() - 0.05) < 4 * math.sqrt(0.05 * 0.95 / n)


def _profiles(R: int) -> ProfileGrid:
    """A smooth random irregularity (as tests/taichi_rail/test_moving_window.py)."""
    rng = np.random.default_rng(1)
    x = np.arange(0.0, 40.0, 0.05)
    values = np.zeros((R, x.size))
    for _ in range(30):
        lam, ph = rng.uniform(1.5, 10.0), rng.uniform(0.0, 2 * np.pi, R)
        values += 0.3e-3 / np.sqrt(30) * np.cos(2 * np.pi * x[None] / lam + ph[:, None])
    return ProfileGrid(np.ascontiguousarray(values), 0.05, 5.0)


def _run(track, x_lead0, steps, advance, prof, support=None, layout=None, every=10):
    model = fixed_mesh_model.build_mesh_model(System(vehicle_preset("bogie-ch6"), track,
                                               HertzContact(), SPEED), x_lead0=x_lead0)
    if layout is not None:
        model = replace(model, supports=layout)
    R = prof.values.shape[0]
    xi0 = prof.at(np.broadcast_to(prof.x0 + model.wheel_x, (R, model.n_w)).copy())
    y = fixed_mesh_model.static_equilibrium(model, xi0, support)
    state = EnsembleState(y, np.zeros_like(y), np.zeros_like(y),
                          model.contact_forces(y, xi0),
                          support=None if support is None else support.copy())
    rec = Records.empty(R, model.n_w, n_track=model.n_track_stats, histories=R,
                        n_hist=steps // every, every=every)
    advance(model, "rk4", state, rec, prof, steps=steps, dt=DT)
    return model, state, rec


def test_pad_and_ballast_factors_kernel_is_the_reference():
    """Two realisations with pad and ballast factors (cov 0.3) on the fixed mesh, 300 steps:
    the Taichi kernel equals the numpy reference to round-off, and the factors matter
    (the pad maxima differ from the uniform track's by more than 1 %)."""
    track = FEDiscreteTrack(**THESIS_MESH)
    n = track.n_sleepers
    layout = fixed_mesh_model.SupportLayout(n, n, pads=True)
    var = SupportVariability(pad_cov=0.3, ballast_cov=0.3)
    support = np.ones((2, layout.width))
    for r in range(2):
        b, p, _ = var.draw(np.random.default_rng(r), n, track.bay)
        support[r, :n], support[r, n:] = b, p
    prof = _profiles(2)
    _, s_ref, r_ref = _run(track, 15.3, 300, reference.advance, prof, support, layout)
    _, s_ker, r_ker = _run(track, 15.3, 300, kernels.advance, prof, support, layout)
    assert np.max(np.abs(s_ker.force - s_ref.force)) < 1e-9 * STATIC
    assert np.max(np.abs(s_ker.y - s_ref.y)) < 1e-12
    assert np.allclose(r_ker.track, r_ref.track, rtol=1e-9)
    _, _, r_one = _run(track, 15.3, 300, kernels.advance, prof)
    assert np.all(np.abs(r_ker.track[:, 0] / r_one.track[:, 0] - 1.0) > 0.01)


def test_hung_sleeper_on_a_moving_window_is_the_fixed_track_one():
    """A hung sleeper defined in track coordinates follows the moving
    window. 11.5 m (19 shifts) on the window from 22.5 m with sequence sleeper 45 hung,
    against the fixed 42 m mesh from 15.3 m (12 bays back) with sleeper 45 - 12 = 33 hung,
    same profile: both wheels pass it at 27.3 m (window) = 20.1 m (fixed) after 4.8 m.
    The hung sleeper raises the peak force (> 0.5 % of P_s above the uniform window;
    measured 14 %), and the window gives the fixed track's forces within 1e-3 P_s (measured
    1.8e-4), the tolerance of the window's truncation test without hung sleepers
    (test_moving_window.py, measured 1.9e-4 there): the hung sleeper is on the mesh from
    the start (statically solved in both) and the window drops only the track's response
    20 m behind."""
    prof = _profiles(1)
    steps = int(11.5 / SPEED / DT)
    fixed_hung = np.ones((1, 70))
    fixed_hung[0, 33] = 0.0
    _, _, fixed = _run(FEDiscreteTrack(**THESIS_MESH), 15.3, steps, kernels.advance, prof,
                       fixed_hung)
    wtrack = FEDiscreteTrack(**THESIS_MESH, moving_window=True)
    layout = fixed_mesh_model.SupportLayout(70, 70 + int(11.5 / 0.6) + 2)
    win_hung = np.ones((1, layout.width))
    win_hung[0, 45] = 0.0
    _, s_win, window = _run(wtrack, 22.5, steps, kernels.advance, prof, win_hung, layout)
    _, _, plain = _run(wtrack, 22.5, steps, kernels.advance, prof)
    hf, hw = fixed.history - STATIC, window.history - STATIC
    assert np.nanmax(hw) - np.nanmax(plain.history - STATIC) > 5e-3 * STATIC
    assert np.nanmax(np.abs(hf - hw)) < 1e-3 * STATIC
    # the support array came back shifted by the 19 window advances
    assert s_win.support[0, 45 - 19] == 0.0 and np.sum(s_win.support[0] == 0.0) == 1


def test_window_support_shift_kernel_is_the_reference():
    """Three window shifts with a hung sleeper at sequence index 38 and pad factors: kernel
    = reference to round-off, and both shift the support array alike."""
    prof = _profiles(1)
    wtrack = FEDiscreteTrack(**THESIS_MESH, moving_window=True)
    layout = fixed_mesh_model.SupportLayout(70, 76, pads=True)
    support = np.ones((1, layout.width))
    support[0, 38] = 0.0
    support[0, 76:] = SupportVariability(pad_cov=0.3).draw(np.random.default_rng(2), 76,
                                                            0.6)[1]
    _, s_ref, r_ref = _run(wtrack, 22.5, 1600, reference.advance, prof, support, layout)
    _, s_ker, r_ker = _run(wtrack, 22.5, 1600, kernels.advance, prof, support, layout)
    assert np.max(np.abs(s_ker.force - s_ref.force)) < 1e-9 * STATIC
    assert np.allclose(r_ker.track, r_ref.track, rtol=1e-9)
    assert np.array_equal(s_ker.support, s_ref.support)
    assert s_ker.support[0, 35] == 0.0


@pytest.mark.parametrize("bad", [dict(pad_cov=-0.1), dict(support_correlation=0.0),
                                 dict(hung_probability=1.0), dict(start_offset=0.6),
                                 dict(start_offset="random")])
def test_track_refuses_bad_values(bad):
    from taichi_rail.errors import ModelError

    with pytest.raises(ModelError) as exc:
        FEDiscreteTrack(**bad)
    key = next(iter(bad))
    assert exc.value.key == f"track.{key}"


def _offset_run(model, prof, support, integrator, dt, steps, advance, **kw):
    R = prof.values.shape[0]
    xi0 = prof.at(np.broadcast_to(prof.x0 + model.wheel_x, (R, model.n_w)).copy())
    y = fixed_mesh_model.static_equilibrium(model, xi0, support)
    force = model.contact_force(model.compression(y, xi0, 0.0,
                                                  model.position_offset(support)))
    state = EnsembleState(y, np.zeros_like(y), np.zeros_like(y), force,
                          support=support.copy())
    rec = Records.empty(R, model.n_w, n_track=model.n_track_stats)
    advance(model, integrator, state, rec, prof, steps=steps, dt=dt, **kw)
    return state, rec


def _offset_case(R: int, pads: bool = True):
    track = FEDiscreteTrack(**THESIS_MESH)
    model = fixed_mesh_model.build_mesh_model(System(vehicle_preset("bogie-ch6"), track,
                                               HertzContact(), SPEED), x_lead0=15.3)
    layout = fixed_mesh_model.SupportLayout(70, 70, pads=pads, offsets=True)
    rng = np.random.default_rng(0)
    support = np.ones((R, layout.width))
    if pads:
        support[:, 70:140] = rng.uniform(0.7, 1.3, (R, 70))
    support[:, -1] = rng.uniform(0.0, 0.6, R)
    return replace(model, supports=layout), support


def _moved(model, support, r):
    """Realisation ``r`` as the model with its leading wheel moved by its offset."""
    return (replace(model, x_lead0=model.x_lead0 + float(support[r, -1]),
                    supports=replace(model.supports, offsets=False)),
            support[r:r + 1, :-1].copy())


@pytest.mark.parametrize(("integrator", "dt"), [
    ("rk4", DT), pytest.param("newmark", 1e-4, marks=pytest.mark.slow)])
def test_start_offsets_per_realisation_one_per_pack(integrator, dt):
    """``start_offset = "uniform"``: each realisation's wheels are its offset further along
    the mesh. With one realisation per pack (``pack = 1``, the CUDA layout; the lane code
    compiles in seconds there) over 200 steps: the kernel equals the numpy reference
    (which runs each realisation as the model with ``x_lead0`` moved, an independent path)
    to round-off, and realisation 2 equals the kernel run of its moved model alone."""
    prof = _profiles(3)
    model, support = _offset_case(3)
    ref, r_ref = _offset_run(model, prof, support, integrator, dt, 200, reference.advance)
    ker, r_ker = _offset_run(model, prof, support, integrator, dt, 200, kernels.advance,
                             pack=1)
    assert np.max(np.abs(ker.force - ref.force)) < 1e-9 * STATIC
    assert np.max(np.abs(ker.y - ref.y)) < 1e-12
    assert np.allclose(r_ker.track, r_ref.track, rtol=1e-9)
    m2, s2 = _moved(model, support, 2)
    one = ProfileGrid(np.ascontiguousarray(prof.values[2:3]), prof.dx, prof.x0)
    alone, _ = _offset_run(m2, one, s2, integrator, dt, 200, kernels.advance, pack=1)
    assert np.max(np.abs(alone.force - ker.force[2])) < 1e-9 * STATIC
    # the offsets matter: realisation 2 differs from its run without offset
    m0 = replace(m2, x_lead0=model.x_lead0)
    still, _ = _offset_run(m0, one, s2, integrator, dt, 200, kernels.advance, pack=1)
    assert np.max(np.abs(still.force - ker.force[2])) > 1e-3 * STATIC


@pytest.mark.slow
@pytest.mark.parametrize(("integrator", "dt"), [("rk4", DT), ("newmark", 1e-4)])
def test_start_offsets_per_realisation_in_packs(integrator, dt):
    """The same with the CPU's packs (8 realisations per lane, each its own offset): kernel
    = reference to round-off (measured 1.2e-9 N rk4, 6e-8 N newmark). Slow: the lane-by-lane
    code compiles for 1-2.5 minutes at L = 8 on a loaded 2-core machine."""
    prof = _profiles(5)
    model, support = _offset_case(5)
    ref, r_ref = _offset_run(model, prof, support, integrator, dt, 200, reference.advance)
    ker, r_ker = _offset_run(model, prof, support, integrator, dt, 200, kernels.advance)
    assert np.max(np.abs(ker.force - ref.force)) < 1e-9 * STATIC
    assert np.allclose(r_ker.track, r_ref.track, rtol=1e-9)
