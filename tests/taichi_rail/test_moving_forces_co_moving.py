"""``vehicle.preset = "moving-force"`` on the co-moving tracks (rigid, discrete-masses,
beam-fd): constant forces without vehicle DOFs through the one ensemble kernel, held to the
numpy reference; on ``beam-fd`` the steady rail deflection under the load through the
campaign path against the damped moving-load closed form of the infinite beam (Frýba) and,
slowly moving, against Hetényi (docs/model.md §4, §5.3, §10)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.receptance import hetenyi_deflection, steady_moving_load_deflection
from ensembles import runner
from ensembles.prediction import case_json, no_prediction_reason, predict_case
from ensembles.spec import load_campaign
from taichi_rail import HertzContact, System, kernels, reference
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.errors import ModelError
from taichi_rail.records import Records
from taichi_rail.system import assemble
from taichi_rail.tracks import make_track
from taichi_rail.vehicles import GRAVITY, MovingForces

LOAD = 1.0e5  # [N]
FORCES = MovingForces(load=LOAD, count=2, spacing=3.0)


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def _system(track: str, speed: float = 45.0, forces: MovingForces = FORCES, **kw) -> System:
    return System(forces, make_track(track, **kw), HertzContact(), speed)


@pytest.mark.parametrize("track", ["rigid", "discrete-masses", "beam-fd"])
@pytest.mark.parametrize(("integrator", "dt"), [("rk4", 1.5e-5), ("newmark", 1e-4)])
def test_kernel_matches_the_reference(track, integrator, dt):
    """From a perturbed start (so that the track moves), 60 steps of the kernel equal the
    numpy reference to round-off (1e-12 of the state's scale); the contact forces are the
    loads exactly, whatever the profile (a rough one is given)."""
    model = build_model(_system(track))
    assert model.prescribed and model.n_v == 0
    R = 3
    rng = np.random.default_rng(5)
    grid = ProfileGrid(np.ascontiguousarray(1e-3 * rng.standard_normal((R, 400))), 0.1, 5.0)
    state = EnsembleState.at_rest(model, np.zeros((R, model.n_w)))
    state.y += 1e-4 * rng.standard_normal(state.y.shape)
    state.v += 1e-2 * rng.standard_normal(state.v.shape)
    ref = state.copy()
    rec, rec_ref = Records.empty(R, model.n_w), Records.empty(R, model.n_w)
    kernels.advance(model, integrator, state, rec, grid, steps=60, dt=dt)
    reference.advance(model, integrator, ref, rec_ref, grid, steps=60, dt=dt)
    assert np.array_equal(state.force, np.broadcast_to(FORCES.static_loads, (R, 2)))
    if model.n:
        scale = np.max(np.abs(ref.y))
        assert scale > 0 and np.max(np.abs(state.y - ref.y)) <= 1e-12 * scale
        assert np.max(np.abs(state.y - EnsembleState.at_rest(
            model, np.zeros((R, 2))).y)) > 1e-6  # the track did move
    np.testing.assert_allclose(rec.stats, rec_ref.stats, rtol=1e-12, atol=1e-15)


def test_static_start_on_the_discrete_masses():
    """Each track mass under its force: (P + m_g g) / k_g, exactly the linear statics."""
    track = make_track("discrete-masses")
    model = build_model(_system("discrete-masses"))
    y = EnsembleState.at_rest(model, np.zeros((2, 2))).y
    expected = (LOAD + track.m_g * GRAVITY) / track.k_g
    np.testing.assert_allclose(y, expected, rtol=1e-13)


def test_assemble_gives_the_track_alone():
    """No vehicle DOFs and no Hertz springs: the monolithic system is the track's."""
    lin = assemble(_system("beam-fd"))
    assert lin.prescribed and lin.vehicle.n_dof == 0
    M, C, K, B, _ = lin.monolithic()
    np.testing.assert_array_equal(K, lin.track.K)
    np.testing.assert_array_equal(B, -lin.track.contact_matrix)


def _campaign_case(track: str, speed: float, extra: str = "", psd: str = ""):
    text = f"""
[campaign]
name = "moving-force-{track}"
[vehicle]
preset = "moving-force"
load = {LOAD}
[track]
model = "{track}"
{extra}
{psd}
[run]
speed = {speed}
distance = 4.0
warmup = 2.0
[ensemble]
size = 1
"""
    return load_campaign(text).cases[0]


def _deflection_under_load(speed: float, nodes: int = 201) -> tuple[float, object]:
    """The campaign's ``rail_displacement_max`` at the load minus the rail's own-weight sag
    mu g / kappa (an infinite beam sags uniformly by that; the loads superpose), [m]."""
    case = _campaign_case("beam-fd", speed, f"nodes = {nodes}")
    res = runner.run_case(case, 0)
    out = runner.case_json(res)
    beam = case.system.track
    rail = out["outputs"]["rail_displacement_max"]["max"]
    assert out["wheels"][0]["std"]["estimate"] == 0.0  # the force is the load
    assert "predicted" not in out["wheels"][0]
    return rail - beam.mu * GRAVITY / beam.kappa, beam


@pytest.mark.parametrize("speed", [45.0, 90.0])
def test_beam_fd_steady_deflection_matches_the_damped_closed_form(speed):
    """Within 2 % of P alpha(0, 0), the damped infinite beam on its
    Kelvin foundation under a constant moving load (wavenumber integral by residues,
    analysis.receptance; checked against quadrature in tests/analysis). The 2 % allows for
    the finite-difference model: h = 0.1 m gives 0.38 % (45 m/s) and 0.39 % (90 m/s)
    measured, O(h²) (next test); the 20 m window's transmitting ends and the integration
    add nothing visible (the start is the FD steady state, which the implicit step keeps).
    The damped closed form is 0.40 % (45 m/s) and 1.63 % (90 m/s) below Hetényi: the FD
    error is bounded at 0.6 % as well, so that the test tells the moving load from the
    static one."""
    w, beam = _deflection_under_load(speed)
    closed = float(steady_moving_load_deflection(0.0, load=LOAD, speed=speed, EI=beam.EI,
                                                 mu=beam.mu, kappa=beam.kappa,
                                                 gamma=beam.gamma))
    err = w / closed - 1.0
    print(f"beam-fd {speed} m/s: {w:.6e} m vs closed form {closed:.6e} m: {err:+.4%}")
    assert abs(err) < 0.02
    assert abs(err) < 0.006


def test_beam_fd_fd_error_converges_as_h_squared():
    """Halving h (401 nodes on the 20 m beam) divides the error at 90 m/s by about 4
    (measured 0.39 % -> 0.098 %): the 2 % margin is the FD model's, not a mistake."""
    kw = dict(load=LOAD, speed=90.0)
    errs = []
    for nodes in (201, 401):
        w, beam = _deflection_under_load(90.0, nodes)
        closed = float(steady_moving_load_deflection(0.0, EI=beam.EI, mu=beam.mu,
                                                     kappa=beam.kappa, gamma=beam.gamma,
                                                     **kw))
        errs.append(w / closed - 1.0)
    assert errs[0] > 0 and 3.5 < errs[0] / errs[1] < 4.5, errs


def test_beam_fd_slowly_moving_load_matches_hetenyi():
    """At 1 m/s (speed ratio 0.002) the deflection under the load is
    Hetényi's P lambda / (2 kappa) within 0.5 %: the FD error of h = 0.1 m is 0.37 %
    (measured; docs/model.md §9), the damping lag at 1 m/s 2e-6."""
    w, beam = _deflection_under_load(1.0)
    het = float(hetenyi_deflection(0.0, load=LOAD, EI=beam.EI, kappa=beam.kappa))
    err = w / het - 1.0
    print(f"beam-fd 1 m/s: {w:.6e} m vs Hetényi {het:.6e} m: {err:+.4%}")
    assert abs(err) < 0.005


@pytest.mark.parametrize("track", ["rigid", "discrete-masses"])
@pytest.mark.filterwarnings("ignore:.*recording window:UserWarning")
def test_campaign_on_the_other_co_moving_tracks(track):
    """The campaign path runs (dt 1 ms on the rigid track: nothing to integrate); the force
    is the load, its peak the load, with a rough profile too."""
    case = _campaign_case(track, 45.0,
                          psd='[irregularity]\npsd = "fra-fryba"\ntrack_class = 4')
    out = runner.case_json(runner.run_case(case, 0))
    w = out["wheels"][0]
    assert w["std"]["estimate"] == 0.0 and w["max"]["max"] == LOAD and w["min"]["min"] == LOAD
    assert out["outputs"]["contact_force_peak"]["max"] == LOAD


@pytest.mark.filterwarnings("ignore:.*recording window:UserWarning")
def test_predict_gives_a_reason_not_a_prediction():
    """``predict`` on moving forces: no prediction and a one-line reason (a random profile
    does not change a prescribed force); the frequency domain itself refuses them."""
    case = _campaign_case("beam-fd", 45.0,
                          psd='[irregularity]\npsd = "fra-fryba"\ntrack_class = 4')
    assert predict_case(case) is None
    js = case_json(case, None)
    assert js["no_prediction"] == no_prediction_reason(case)
    assert "prescribed" in js["no_prediction"] and "predicted" not in js["wheels"][0]
    from analysis.frequency import predict

    with pytest.raises(ModelError, match="vehicle.preset"):
        predict(case.system, case.psd)
