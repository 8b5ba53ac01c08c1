"""The ``fe-discrete`` option ``interior_flexibility`` (docs/model.md §5.4): the static
flexibility ``g(x)`` of the loaded element in series with each wheel's Hertz contact, in
the kernels, the numpy reference, the static state and the frequency domain. Each check is
against something independent:

* the series law against a bracketing root finder (scipy) and its fixed Newton count
  against the dimensionless problem it solves;
* the static state against the exact static deflection (a mesh with a node at the load:
  the interdependent Timoshenko element is exact there);
* the Taichi kernel against the numpy reference, per realisation, to round-off;
* the bay receptance against the exact periodic rail of tests/exact/periodic_timoshenko.py;
* the exact periodic sleeper passing against the time domain's smooth run;
* the key's validation.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

from analysis import periodic_passing as pp
from analysis.bay_average import BayReceptance
from ensembles.discrete_check import campaign_text
from ensembles.spec import CampaignError, load_campaign
from scripts import fe_discrete_mesh_convergence as conv
from taichi_rail import fixed_mesh_model, reference
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid
from taichi_rail.contact import (
    SERIES_ITERATIONS,
    HertzContact,
    series_hertz_force,
    series_linear_force,
)
from taichi_rail.errors import ModelError
from taichi_rail.fixed_mesh_model import SupportLayout
from taichi_rail.integrators import stable_dt_for
from taichi_rail.records import RAIL_MAX, Records
from taichi_rail.system import System, assemble
from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
from taichi_rail.vehicles import vehicle_preset
from tests.analysis.test_periodic_passing import time_domain_and_periodic_rms
from tests.exact.periodic_timoshenko import point_receptance
from tests.taichi_rail.test_fe_time_domain import _compare as compare_kernel_with_reference

C_H = 1.0e11


def _bogie(track, x_lead0=11.0, c=40.0, linear=False):
    return fixed_mesh_model.build_mesh_model(
        System(vehicle_preset("bogie-ch6"), track, HertzContact(linear=linear), c),
        x_lead0=x_lead0)


# ---------------------------------------------------------------------------- the law
def test_series_newton_reaches_round_off():
    """In ``u = sqrt(delta_H) / u*`` the law is ``v² + ε v³ = 1 + ε`` (root 1) with
    ``ε = g c_H sqrt(delta_H)``: from ``v0 = sqrt(1 + ε)`` the fixed iterations reach
    ``|v³ - 1| <= 1e-15`` for every ``ε <= 10`` (the default mesh: ε = 0.47 at the static
    load), and 5 iterations already for ``ε <= 1`` (measured: 5 for ε <= 1, 7 for 5, 8
    for 10)."""
    for eps in np.geomspace(1e-6, 10.0, 60):
        P = series_hertz_force(1.0 + eps, eps, 1.0)  # c_H = 1, g = ε: u* = 1
        assert abs(P - 1.0) <= 1e-15, eps
    assert SERIES_ITERATIONS == 8

    def residual_after(n, eps):
        v = math.sqrt(1.0 + eps)
        for _ in range(n):
            v -= (v * v + eps * v**3 - 1.0 - eps) / (2.0 * v + 3.0 * eps * v * v)
        return abs(v**3 - 1.0)

    assert residual_after(5, 1.0) < 1e-15
    assert residual_after(6, 10.0) > 1e-12  # 8, not fewer, for ε up to 10


def test_series_law_against_a_root_finder():
    """Forces 1 N ... 2 MN, ``g`` 0 ... 1e-9 m/N: the series law against brentq on ``P =
    c_H max(delta - g P, 0)^1.5`` (xtol 1e-13 of the force), within 1e-12 relative; 0 for
    ``delta <= 0``; the linearised law's closed form satisfies its own equation to 1e-12."""
    for g in (0.0, 1e-11, 4.1e-10, 1e-9):
        for P_true in (1.0, 1e3, 1.49e5, 6e5, 2e6):
            delta = (P_true / C_H) ** (2.0 / 3.0) + g * P_true
            P = float(series_hertz_force(delta, g, C_H))
            ref = brentq(lambda p, d=delta, g=g: p - C_H * max(d - g * p, 0.0) ** 1.5,
                         0.0, C_H * delta**1.5, xtol=1e-13 * P_true, rtol=1e-15)
            assert P == pytest.approx(ref, rel=1e-12)
            assert P == pytest.approx(P_true, rel=1e-12)
    assert np.all(series_hertz_force(np.array([-1e-4, 0.0]), 4e-10, C_H) == 0.0)
    Ps, kH, ds = 1.49e5, 1.7e9, 1.3e-4
    d = np.linspace(0.0, 3e-4, 7)
    P = series_linear_force(d, 4e-10, Ps, kH, ds)
    np.testing.assert_allclose(P, Ps + kH * (d - 4e-10 * P - ds), rtol=1e-12)


# ---------------------------------------------------------------------------- statics
@pytest.mark.parametrize("xi", [0.25, 0.5, 0.75])
def test_static_deflection_exact_anywhere_in_an_element(xi):
    """bogie-ch6 at rest with both wheels ``ξ`` into an element of the thesis mesh
    (2 elements per bay, 0.3 m; both wheels are 5 bays apart, the same phase). The wheels'
    part of the static rail deflection under them (the state minus the track at rest under
    its own weight; linear supports: superposition) equals the exact static deflection
    under the two static loads, from a mesh with 8 elements per bay, which has nodes at
    these points (the interdependent element is statically exact on nodes): 1e-9
    relative. The contact forces equal the static loads (1e-9) and the state is at rest
    (``M a`` < 1e-8 of the static load). Without the option the deflection is 2.4-3.7 %
    low (the shape functions' miss)."""
    x_lead0 = 0.3 + 0.6 * 25 + xi * 0.3  # ξ past sleeper 25
    out = {}
    for flag in (False, True):
        model = _bogie(FEDiscreteTrack(elements_per_bay=2, interior_flexibility=flag),
                       x_lead0=x_lead0)
        xi0 = np.zeros((1, model.n_w))
        y = fixed_mesh_model.static_equilibrium(model, xi0)
        P = model.contact_forces(y, xi0)
        np.testing.assert_allclose(P[0], model.static_loads, rtol=1e-9)
        a = model.acceleration(y, np.zeros_like(y), P, 0.0)
        assert np.max(np.abs(model.mesh.M @ a[0, model.n_v:])) < 1e-8 * model.static_loads[0]
        rest = np.zeros_like(y)
        rest[0, model.n_v:] = model.mesh.rest_state
        out[flag] = (model.rail_under_wheels(y, P)[0]
                     - model.rail_displacement(rest)[0])
    x = x_lead0 + model.wheel_x
    exact = FEDiscreteTrack(elements_per_bay=8).static_response(
        x, model.static_loads).deflection_at_loads
    np.testing.assert_allclose(out[True], exact, rtol=1e-9)
    miss = 1.0 - out[False] / exact
    assert np.all((miss > 0.02) & (miss < 0.04))


# ---------------------------------------------------------------------------- kernel
def _profile(R, x0=4.0, n=160, dx=0.05, amplitude=2e-4):
    x = np.arange(n) * dx
    rng = np.random.default_rng(5)
    vals = sum(amplitude * rng.uniform(0.2, 1.0) * np.sin(2 * np.pi * x / lam
                                                           + rng.uniform(0, 6.3, (R, 1)))
               for lam in (0.31, 0.7, 2.3))
    return ProfileGrid(np.ascontiguousarray(vals), dx, x0)


def _compare(model, st0, prof, steps, dt, integrator):
    """Kernel and reference from ``st0`` (tests/taichi_rail/test_fe_time_domain.py's
    comparison): every final state and record within 1e-9 of each column's scale (the
    implicit step's states of the whole state's). A column that stays below 1e-4 of its
    array's largest value (a DOF the waves have hardly reached: 2e-12 m where the state is
    1e-2 m, with the same 1e-20 m differences without the option) is held to 1e-13 of that
    instead: round-off."""
    return compare_kernel_with_reference(model, st0, prof, steps, dt, integrator, floor=1e-4)


def _start(model, prof, R, support=None):
    X0 = np.broadcast_to(prof.x0 + model.wheel_x, (R, model.n_w)).copy()
    xi0 = prof.at(X0) + prof.flat_depth(0.0)
    y = np.ascontiguousarray(fixed_mesh_model.static_equilibrium(model, xi0, support))
    P = np.ascontiguousarray(model.contact_forces(y, xi0, 0.0,
                                                  model.position_offset(support)))
    return EnsembleState(y, np.zeros_like(y), np.zeros_like(y), P, support=support)


@pytest.mark.parametrize("integrator", ["rk4", "newmark"])
@pytest.mark.parametrize("linear", [False, True])
def test_kernel_matches_reference(integrator, linear):
    """bogie-ch6 at 40 m/s with the option on the thesis mesh (0.3 m elements, where ``g``
    is largest; the kernel's code is the same on every mesh, the default one is checked
    below), two realisations of a rough profile (0.2 mm sines), 150 steps at the explicit
    step; nonlinear or linear Hertz. Kernel and reference agree to 1e-9 of each quantity's
    scale, and the option changes the forces (it is in the kernel: > 0.5 % of the dynamic
    force)."""
    model = _bogie(FEDiscreteTrack(elements_per_bay=2, interior_flexibility=True),
                   linear=linear)
    assert model.interior_flexibility
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    prof = _profile(2)
    rk = _compare(model, _start(model, prof, 2), prof, 150, dt, integrator)
    plain = _bogie(FEDiscreteTrack(**THESIS_MESH), linear=linear)
    st = _start(plain, prof, 2)
    rec = Records.empty(2, 2, n_track=plain.n_track_stats)
    reference.advance(plain, integrator, st, rec, prof, steps=150, dt=dt)
    dyn = np.max(np.abs(rk.stats[:, :, 3] - model.static_loads))
    assert np.max(np.abs(rk.stats[:, :, 3] - rec.stats[:, :, 3])) > 5e-3 * dyn
    assert np.all(rk.stats[:, :, RAIL_MAX] > 0.0)


def test_kernel_matches_reference_on_the_default_mesh():
    """The same on the default mesh (4 elements per bay with the option), nonlinear Hertz,
    the implicit step (the default method there), 100 steps: 1e-9."""
    track = FEDiscreteTrack()
    assert track.interior_flexibility and track.elements_per_bay == 4
    model = _bogie(track)
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    prof = _profile(2)
    _compare(model, _start(model, prof, 2), prof, 100, dt, "newmark")


def test_kernel_matches_reference_flat_and_offsets():
    """Nonlinear Hertz with loss of contact (a 90 mm x 0.93 mm flat whose impact falls in
    400 RK4 steps) and per-realisation start offsets (the kernel's lane-by-lane wheel
    positions, the reference one realisation at a time): 1e-9. On the default mesh (4
    elements per bay with the option)."""
    track = FEDiscreteTrack()
    model = _bogie(track)
    layout = SupportLayout(track.n_sleepers, track.n_sleepers, offsets=True)
    model = dataclasses.replace(model, supports=layout)
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    shape = np.zeros((2, 3))
    shape[0] = (0.09, 0.00093, 2 * math.pi * 0.40)
    base = _profile(2, amplitude=0.0)
    prof = ProfileGrid(base.values, base.dx, base.x0, np.array([[0.05, 0.0], [0.15, 0.0]]),
                       shape)
    support = np.ones((2, layout.width))
    support[:, -1] = (0.07, 0.21)
    rk = _compare(model, _start(model, prof, 2, support), prof, 400, dt, "rk4")
    assert np.all(rk.stats[:, 0, 5] > 0.0)  # LOSS: the flat made the wheel lose contact


# ---------------------------------------------------------------------------- frequency
def test_bay_receptance_against_the_exact_periodic_rail():
    """Point receptance inside an element with the option against the exact infinite
    periodic rail: at ``ω = 0`` exact (1e-9) on 2 elements per bay at ``s = bay/8`` and
    ``3 bay/10``; over 20–800 Hz within 3 % at ``s = bay/8`` with 6 elements per bay
    (measured 0.66 %; without the option 9.3 %, docs/model.md §5.4), on a 60-bay mesh."""
    f = conv.frequencies(100)
    for epb, s_frac, tol in ((2, 1 / 8, None), (2, 0.3, None), (6, 1 / 8, 0.03)):
        values = {}
        for flag in (False, True):
            tr = FEDiscreteTrack(elements_per_bay=epb, length=36.0, interior_flexibility=flag)
            s = s_frac * tr.bay
            br = BayReceptance(tr, np.array([s]), np.ones(1),
                               np.array([[tr.bay * 30.5 + s]]))
            values[flag] = br(np.concatenate([[0.0], 2 * np.pi * f]))[:, 0, 0, 0]
        oracle = conv.oracle_track(tr)
        a0 = point_receptance(oracle, np.zeros(1), s)[0]
        assert values[True][0] == pytest.approx(a0, rel=1e-9)
        assert abs(values[False][0] / a0 - 1.0) > 5e-3  # g: 0.9-3.7 % of the flexibility
        if tol is not None:
            a = point_receptance(oracle, f, s)
            assert np.max(np.abs(values[True][1:] / a - 1.0)) <= tol
            assert np.max(np.abs(values[False][1:] / a - 1.0)) > 2 * tol


def test_flexibility_harmonics_against_quadrature():
    """``ĝ_k`` of the Bloch cell (exact per element) against the trapezoidal rule on
    ``local_flexibility`` over a bay (20 001 points; g is continuous and periodic with
    kinks at the nodes: 1e-8 of ĝ_0), on the thesis mesh's 0.3 m elements."""
    track = FEDiscreteTrack(elements_per_bay=2, interior_flexibility=True)
    cell = pp.BlochCell.from_track(track)
    x0 = track.bay * (0.5 + track.n_sleepers // 2)
    x = np.linspace(0.0, track.bay, 20001)
    g = track.local_flexibility(x0 + x)
    k = np.arange(-6, 7)
    ref = np.array([np.trapezoid(g * np.exp(-1j * kk * cell.q0 * x), x) for kk in k])
    ref /= track.bay
    got = cell.flexibility_harmonics(k)
    assert np.max(np.abs(got - ref)) < 1e-8 * abs(ref[6])
    assert pp.BlochCell.from_track(FEDiscreteTrack(interior_flexibility=False)).interior is None


def _smooth_case(speed, flag, elements_per_bay=2):
    text = campaign_text(speed, 30.0, 1, smooth=True, warmup_time=2.0)
    extra = (f"\nelements_per_bay = {elements_per_bay}"
             f"\ninterior_flexibility = {str(flag).lower()}")
    text = text.replace("moving_window = true", "moving_window = true" + extra, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_campaign(text).cases[0]


def test_periodic_passing_against_the_time_domain_smooth_run():
    """40 m/s, bogie-ch6, hertz-linear, one smooth realisation with the option (2 s
    warm-up, 30 m recorded, the step rule's dt), as
    tests/analysis/test_periodic_passing.py without it: the exact periodic sleeper
    passing within 1 % on both wheels (measured -0.41 % front, -0.46 % rear at the default
    2 kHz truncation; with harmonics to 6 kHz -0.13 %, -0.18 %: ``g`` has kinks at the
    nodes, so its harmonics decay only as k⁻²). The option halves the sleeper-passing
    RMS on the default mesh (5355 -> 2778 N front)."""
    td, new = time_domain_and_periodic_rms(_smooth_case(40.0, True))
    for j in range(2):
        assert new[j] == pytest.approx(td[j], rel=1e-2)
    plain = pp.periodic_sleeper_passing(assemble(_smooth_case(40.0, False).system),
                                        _smooth_case(40.0, False).system.track)
    assert plain[0].rms > 1.5 * new[0]


# ---------------------------------------------------------------------------- the key
def test_key_validation():
    """A non-boolean value is refused, naming the key, the value and what is allowed,
    in the model and through a campaign."""
    with pytest.raises(ModelError) as exc:
        FEDiscreteTrack(interior_flexibility=1)
    assert exc.value.key == "track.interior_flexibility"
    assert "true or false" in str(exc.value)
    text = campaign_text(40.0, 30.0, 1, smooth=True, warmup_time=2.0).replace(
        "moving_window = true", "moving_window = true\ninterior_flexibility = 1", 1)
    with pytest.raises(CampaignError) as err:
        load_campaign(text)
    assert err.value.key == "track.interior_flexibility"
    assert "1" in str(err.value) and "true or false" in str(err.value)
    assert FEDiscreteTrack.PARAMETERS["interior_flexibility"].value is True  # the default


# ---------------------------------------------------------------------------- the bridge
def _simply_supported(x, xl, P, EI, L):
    """Exact Euler deflection [m] at ``x`` of a simply supported beam (span ``L``) under a
    point force ``P`` [N] at ``xl`` (Green's function, no package code)."""
    a, b = (x, xl) if x <= xl else (xl, x)
    return P * a * (L - b) * (L**2 - a**2 - (L - b) ** 2) / (6.0 * EI * L)


@pytest.mark.parametrize("with_track", [False, True])
def test_bridge_static_and_kernel(with_track):
    """The bridge's option (an Euler element clamped at its nodes, ``a³b³/(3 EI l³)``):
    without the track, bogie-ch6 at rest with both wheels inside deck elements (ξ = 0.3
    and 0.1): the deck deflection under each wheel (shape functions plus ``g P``) equals the
    exact simply supported beam's under the two static loads (1e-9; Hermite elements are
    exact at nodes for point loads, and ``g`` is the exact interior part). With the track:
    kernel against reference for Newmark, nonlinear Hertz, 100 steps on a rough profile
    (1e-9)."""
    from taichi_rail.tracks.bridge import BridgeTrack

    track = BridgeTrack(with_track=with_track, interior_flexibility=True)
    if not with_track:
        h = track.element_length
        x_lead0 = 8 * h + 0.3 * h  # leading wheel at ξ = 0.3 of element 8
        model = fixed_mesh_model.build_mesh_model(
            System(vehicle_preset("bogie-ch6"), track, HertzContact(), 40.0), x_lead0=x_lead0)
        x = model.wheel_positions(0.0)
        assert np.all((x > 0.0) & (x < track.span))
        xi0 = np.zeros((1, model.n_w))
        y = fixed_mesh_model.static_equilibrium(model, xi0)
        P = model.contact_forces(y, xi0)
        np.testing.assert_allclose(P[0], model.static_loads, rtol=1e-9)
        exact = [sum(_simply_supported(xi, xl, p, track.EI, track.span)
                     for xl, p in zip(x, model.static_loads, strict=True)) for xi in x]
        np.testing.assert_allclose(model.rail_under_wheels(y, P)[0], exact, rtol=1e-9)
        miss = 1.0 - model.rail_displacement(y)[0] / exact  # g P alone: 1e-5 of it
        assert np.all(miss > 1e-6)
        assert np.all(model.local_flexibility(0.0) > 0.0)
        return
    model = fixed_mesh_model.build_mesh_model(
        System(vehicle_preset("bogie-ch6"), track, HertzContact(), 40.0), x_lead0=-2.0)
    assert model.interior_flexibility
    dt = 2e-5
    prof = _profile(2, x0=4.0, n=200)
    _compare(model, _start(model, prof, 2), prof, 100, dt, "newmark")
