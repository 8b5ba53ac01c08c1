"""The fe-discrete track, time domain (thesis Ch. 6, docs/model.md §5.4, §6): independent checks.

* a slow moving force over a sleeper against the direct static solution of a much finer
  mesh (``FEDiscreteTrack(elements_per_bay=16).static_response``, own weight included on
  both sides);
* the Taichi kernel against the numpy reference (nonlinear Hertz, wheel flat with loss of
  contact, lift-off, hung sleepers) to round-off;
* the static initial state (zero residual, contact forces = static loads);
* lift-off on/off on smooth track (thesis §6.2.3: < 1 % apart);
* a hung sleeper raises rail deflection and contact force (thesis §6.4.2);
* wheel-flat phase semantics through a campaign (distinct maxima, chunk-independent).

The model-level checks run on the thesis mesh (``THESIS_MESH``: half the DOFs of the
default; the numbers quoted were measured there); the default mesh's kernel, with the
interior flexibility, is checked in tests/taichi_rail/test_interior_flexibility.py.
"""

import math

import numpy as np
import pytest

from ensembles.runner import run_case
from ensembles.spec import load_campaign
from taichi_rail import fixed_mesh_model, kernels, reference
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid
from taichi_rail.contact import HertzContact
from taichi_rail.integrators import stable_dt_for
from taichi_rail.records import Records
from taichi_rail.system import System
from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
from taichi_rail.vehicles import MovingForces, vehicle_preset

STATIC = 149034.5  # bogie-ch6 static load [N] (docs/model.md §4), = the thesis's 15,192 kg force
SLEEPER = 35  # sleeper 35 at x = 21.3 m (sleepers at bay/2 + k bay)


def _grid(R, x0, distance, dx=0.05):
    return ProfileGrid(np.zeros((R, int((x0 + distance) / dx) + 8)), dx, x0)


def _at_rest(model, R, support=None, profiles=None):
    xi0 = np.zeros((R, model.n_w))
    if profiles is not None and profiles.flat_phase is not None:
        xi0 = xi0 + profiles.flat_depth(0.0)
    y = np.ascontiguousarray(fixed_mesh_model.static_equilibrium(model, xi0, support))
    P = np.ascontiguousarray(model.contact_forces(y, xi0))
    sup = None if support is None else np.ascontiguousarray(support, dtype=float)
    return EnsembleState(y, np.zeros_like(y), np.zeros_like(y), P, support=sup)


# ---------------------------------------------------------------------------- (a) statics
@pytest.mark.parametrize("integrator", ["rk4", "newmark"])
@pytest.mark.parametrize("x_end", [0.3 + 0.6 * SLEEPER, 0.15 + 0.6 * SLEEPER])  # sleeper / 1/4 bay
def test_slow_moving_force_matches_fine_mesh_statics(x_end, integrator):
    """A 149 kN force moving at 1 m/s for 0.1 m up to ``x_end`` (epb 2, the thesis mesh) vs
    the direct static solution with 16 elements per bay, own weight in both.

    Tolerance 1 % on pad force, ballast force (the sleepers under / beside the force) and
    rail deflection under the force. Over a sleeper the force is on a node, where the
    interdependent Timoshenko element is statically exact; a quarter bay past a sleeper
    (mid-element of the 0.3 m elements) the nodal values are still exact but the shape
    functions miss the in-element deflection, so the deflection there is compared after
    adding ``local_flexibility`` (without it: 3.6 % low, checked to be > 1.5 % low).
    Measured: pad and ballast forces within 0.07 %, deflection within 0.004 % (the residual
    is the quasi-static lag at 1 m/s). The implicit step runs at the step rule's 1e-3 s cap
    (100 steps, where RK4 at its stability step takes 3.2e3)."""
    track = FEDiscreteTrack(**THESIS_MESH)
    c, dist = 1.0, 0.1
    model = fixed_mesh_model.build_mesh_model(
        System(MovingForces(STATIC, 1, 0.0), track, HertzContact(), c), x_lead0=x_end - dist)
    step = (1e-3 if integrator == "newmark"
            else stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4"))
    steps = math.ceil(dist / (c * step))
    dt = dist / (c * steps)
    st = _at_rest(model, 1)
    prof = _grid(1, 1.0, dist)
    rec = Records.empty(1, 1, n_track=model.n_track_stats)
    kernels.advance(model, integrator, st, rec, prof, steps=steps, dt=dt)
    t = steps * dt
    u, v = st.y[:, model.n_v:], st.v[:, model.n_v:]
    pad, bal = model.mesh.support_forces(u, v, np.ones((1, track.n_sleepers)))
    w = model.rail_displacement(st.y, t)[0, 0]

    ref = FEDiscreteTrack(elements_per_bay=16).static_response(x_end, STATIC, self_weight=True)
    over = abs(x_end - (0.3 + 0.6 * SLEEPER)) < 1e-9
    near = [SLEEPER] if over else [SLEEPER - 1, SLEEPER]
    for s in near:
        assert pad[0, s] == pytest.approx(ref.pad_forces[s], rel=1e-2)
        assert bal[0, s] == pytest.approx(ref.ballast_forces[s], rel=1e-2)
    w_ref = ref.deflection_at_loads[0]
    if over:
        assert w == pytest.approx(w_ref, rel=1e-2)
    else:
        assert w + float(track.local_flexibility(x_end)) * STATIC == pytest.approx(w_ref,
                                                                                  rel=1e-2)
        assert w < 0.985 * w_ref  # the documented shape-function miss (docs/model.md §5.4)


# ---------------------------------------------------------------------------- (b) kernel
def _bogie_model(track, x_lead0=11.0, c=40.0):
    return fixed_mesh_model.build_mesh_model(
        System(vehicle_preset("bogie-ch6"), track, HertzContact(), c), x_lead0=x_lead0)


def _compare(model, st0, prof, steps, dt, integrator="rk4", floor=0.0):
    """Kernel and reference from ``st0``: every final state and record within 1e-9 of each
    column's scale (below). ``floor``: a column that stays below ``floor`` of its array's
    largest value is held to 1e-9 of ``floor`` times that instead (round-off in a DOF the
    waves have hardly reached); 0 holds every column to its own scale."""
    R = st0.y.shape[0]
    out = []
    for adv in (kernels.advance, reference.advance):
        st = EnsembleState(st0.y.copy(), st0.v.copy(), st0.a_prev.copy(), st0.force.copy(),
                           support=None if st0.support is None else st0.support.copy())
        rec = Records.empty(R, model.n_w, n_track=model.n_track_stats, histories=R,
                            n_hist=steps // 5, every=5)
        adv(model, integrator, st, rec, prof, steps=steps, dt=dt)
        out.append((st, rec))
    (sk, rk), (sr, rr) = out
    for k, (a, b) in enumerate(((sk.y, sr.y), (sk.v, sr.v), (sk.force, sr.force),
                                (rk.history, rr.history), (rk.track, rr.track),
                                (rk.stats, rr.stats))):
        a, b = np.nan_to_num(a), np.nan_to_num(b)
        # each column's scale; the implicit step's states to the whole state's scale: its
        # solve with S_t (the kernel's banded factor, the reference's dense inverse) spreads
        # round-off over every DOF, and a DOF that stays 1e-5 of the largest (a hanging
        # sleeper's rotation) sees it at 1e-9 of its own size
        axes = tuple(range(b.ndim - (0 if integrator == "newmark" and k < 2 else 1)))
        scale = np.maximum(np.max(np.abs(b), axis=axes, keepdims=True),
                           max(floor * np.max(np.abs(b)), 1e-300))
        assert np.max(np.abs(a - b) / scale) < 1e-9, k
    return rk


@pytest.mark.parametrize("integrator", ["rk4", "newmark"])
def test_kernel_matches_reference_wheel_flat_lift_off(integrator):
    """bogie-ch6 at 40 m/s, nonlinear Hertz, lift-off, a 90 mm x 0.93 mm flat on the leading
    wheel whose impact falls inside 400 steps (loss of contact and recovery), two
    realisations with different flat phases. Tolerance 1e-9 of each quantity's scale. (The
    implicit step at the explicit step size: the same steps, so the same events.)"""
    track = FEDiscreteTrack(**THESIS_MESH, lift_off=True)
    model = _bogie_model(track)
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    steps = 400
    shape = np.zeros((2, 3))
    shape[0] = (0.09, 0.00093, 2 * math.pi * 0.40)
    phase = np.array([[0.05, 0.0], [0.15, 0.0]])
    base = _grid(2, 4.0, 1.0)
    prof = ProfileGrid(base.values, base.dx, base.x0, phase, shape)
    st0 = _at_rest(model, 2, profiles=prof)
    rk = _compare(model, st0, prof, steps, dt, integrator)
    assert np.all(rk.stats[:, 0, 5] > 0.0)  # LOSS: the flat made the wheel lose contact
    assert np.all(rk.stats[:, 0, 3] > 2.0 * STATIC)  # and the impact followed


@pytest.mark.parametrize("integrator", ["rk4", "newmark"])
def test_kernel_matches_reference_hung_sleepers(integrator):
    """Same vehicle, linear supports, per-realisation ballast factors: none / one / two hung
    sleepers under the leading wheel's path, a short run over them (300 steps)."""
    track = FEDiscreteTrack(**THESIS_MESH)
    model = _bogie_model(track, x_lead0=21.0)
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    support = np.ones((3, track.n_sleepers))
    support[1, SLEEPER] = 0.0
    support[2, [SLEEPER, SLEEPER + 1]] = 0.0
    prof = _grid(3, 4.0, 1.0)
    st0 = _at_rest(model, 3, support)
    rk = _compare(model, st0, prof, 300, dt, integrator)
    # hung sleepers deflect the rail more under the wheel (the static state already)
    assert rk.stats[1, 0, 8] > 1.2 * rk.stats[0, 0, 8]
    assert rk.stats[2, 0, 8] > rk.stats[1, 0, 8]


# ---------------------------------------------------------------------------- (c) static
@pytest.mark.parametrize("lift_off", [False, True])
def test_static_equilibrium_has_no_residual(lift_off):
    """Smooth track, bogie-ch6 at rest at 11 m: accelerations vanish (force residual
    ``M a`` < 1e-8 of the static load on every DOF, vehicle accelerations < 1e-8 g) and the
    contact forces equal the static loads (1e-9 relative)."""
    track = FEDiscreteTrack(**THESIS_MESH, lift_off=lift_off)
    model = _bogie_model(track)
    st = _at_rest(model, 1)
    assert model.static_loads == pytest.approx([STATIC, STATIC], rel=1e-6)
    assert st.force[0] == pytest.approx(model.static_loads, rel=1e-9)
    a = model.acceleration(st.y, st.v, st.force, 0.0)
    nv = model.n_v
    assert np.max(np.abs(a[0, :nv])) < 1e-8 * 9.81
    residual = model.mesh.M @ a[0, nv:]
    assert np.max(np.abs(residual)) < 1e-8 * STATIC
    # the same with a hung sleeper under the leading wheel (linear supports)
    if not lift_off:
        sup = np.ones((1, track.n_sleepers))
        sup[0, 18] = 0.0
        sh = _at_rest(model, 1, sup)
        assert sh.force[0] == pytest.approx(model.static_loads, rel=1e-9)
        ah = model.acceleration(sh.y, sh.v, sh.force, 0.0, sup)
        assert np.max(np.abs(model.mesh.M @ ah[0, nv:])) < 1e-8 * STATIC


# ---------------------------------------------------------------------------- campaigns
CAMPAIGN = """
[campaign]
name = "t"
seed = 3
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
{track}
[irregularity]
psd = "none"
[run]
speed = {speed}
distance = {distance}
warmup = 7.0
[ensemble]
size = {size}
chunk = {chunk}
{defect}
"""


def _run(track="", speed=40.0, distance=11.0, size=1, chunk=1, defect=""):
    camp = load_campaign(CAMPAIGN.format(track=track, speed=speed, distance=distance,
                                         size=size, chunk=chunk, defect=defect))
    return run_case(camp.cases[0], camp.seed)


def test_smooth_steady_state_and_lift_off():
    """Smooth track, 40 m/s, 11 m (recorded from the rear wheel at 15 m to the leading wheel
    at 22 m). The contact force stays within 15 % of static (thesis §6.2.3: about ±5 %;
    measured +8.5 / -5.7 %, the sleeper-passing variation), lift-off changes the maximum
    and minimum by < 2 % of static (thesis: < 1 %; measured 0.2 % / 1.3 %: the leading
    wheel's minimum) with the thesis's signs (higher max, lower min, 0.1 % slack), and the
    pad and ballast peaks are 60-75 kN (thesis Fig. 6.2: ≈ 65 kN under a single force)."""
    lin, non = _run(), _run(track="lift_off = true")
    for r in (lin, non):
        assert np.all(r.summaries["max"] < 1.15 * STATIC)
        assert np.all(r.summaries["min"] > 0.85 * STATIC)
        assert np.all(r.summaries["loss_of_contact_time"] == 0.0)
        assert 60e3 < r.outputs["pad_force_max"][0] < 75e3
        assert 60e3 < r.outputs["ballast_force_max"][0] < 75e3
    dmax = non.summaries["max"].max() - lin.summaries["max"].max()
    dmin = non.summaries["min"].min() - lin.summaries["min"].min()
    assert abs(dmax) < 0.02 * STATIC and abs(dmin) < 0.02 * STATIC
    assert dmax > -1e-3 * STATIC and dmin < 1e-3 * STATIC


def test_hung_sleeper_raises_deflection_and_force():
    """One hung sleeper (35, x = 21.3 m) at 40 m/s vs full support: the max rail deflection
    under the wheels rises by > 30 % (thesis §6.4.2: ≈ 1.8-2 x) and the max contact force by
    > 1 % of static (thesis: + 9 % at 40 m/s); two consecutive hung sleepers more than one."""
    kw = dict(distance=15.0)
    base = _run(**kw)
    one = _run(defect='[[defect]]\nkind = "hung-sleeper"\nsleepers = [35]', **kw)
    two = _run(defect='[[defect]]\nkind = "hung-sleeper"\nsleepers = [35, 36]', **kw)
    d0, d1, d2 = (r.outputs["rail_displacement_max"][0] for r in (base, one, two))
    p0, p1, p2 = (r.summaries["max"].max() for r in (base, one, two))
    assert d1 > 1.3 * d0 and d2 > 1.1 * d1
    assert p1 > p0 + 0.01 * STATIC and p2 > p1


@pytest.fixture(scope="module")
def flat_grid_runs():
    """phase = "grid", size 4 (first contact at 0, 0.15, 0.3, 0.45 m past the sleeper),
    40 m/s, run with chunk 4 and with chunk 3."""
    flat = ('[[defect]]\nkind = "wheel-flat"\nwheel = 0\nlength = 0.09\ndepth = 0.00093\n'
            'radius = 0.40\nphase = "grid"')
    return _run(size=4, chunk=4, defect=flat), _run(size=4, chunk=3, defect=flat)


def test_wheel_flat_phase_grid_distinct(flat_grid_runs):
    """The leading wheel's peaks are distinct (spread > 2 % of static), every impact exceeds
    2 x static, the smooth rear wheel's maxima stay well below them, and chunk 4 and chunk 3
    agree to 1e-12 relative."""
    a, b = flat_grid_runs
    m = a.summaries["max"][:, 0]
    assert np.unique(m).size == 4
    assert m.max() - m.min() > 0.02 * STATIC
    assert np.all(m > 2.0 * STATIC)
    assert np.all(a.summaries["max"][:, 1] < 0.6 * m)  # the smooth rear wheel
    for key in ("max", "min", "rms", "rail_max"):
        np.testing.assert_allclose(a.summaries[key], b.summaries[key], rtol=1e-12, atol=0)
    for key in a.outputs:
        np.testing.assert_allclose(a.outputs[key], b.outputs[key], rtol=1e-12, atol=0)


def test_wheel_flat_phase_grid_chunk_bitwise(flat_grid_runs):
    """docs/campaign.md: ``ensemble.chunk`` does not change results: the stored maxima are bitwise
    equal for chunk 4 and chunk 3."""
    a, b = flat_grid_runs
    for key in ("max", "min", "rms", "rail_max"):
        assert np.array_equal(a.summaries[key], b.summaries[key]), key
    for key in a.outputs:
        assert np.array_equal(a.outputs[key], b.outputs[key]), key
