"""The exact periodic steady state of the sleeper passing (:mod:`analysis.periodic_passing`)
against independent references: quadrature of the load transform, the finite mesh's static
bay-mean deflection, the frozen-receptance harmonic balance in the quasi-static limit, the
first-order model at low speed, the smeared (uniform) support, truncation convergence and
the time domain's own smooth run."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from analysis import periodic_passing as pp
from analysis.bay_average import bay_receptance
from analysis.frequency import sleeper_passing, vehicle_receptance
from ensembles.discrete_check import campaign_text
from ensembles.spec import load_campaign
from taichi_rail.system import assemble
from taichi_rail.tracks import THESIS_MESH, FEDiscreteTrack


def _case(speed: float, mesh: dict | None = THESIS_MESH):
    """The smooth check case at ``speed`` [m/s] on ``mesh`` (track keys; ``None``: the
    default mesh). The checks of the method run on the thesis mesh, where they were
    measured; the time-domain comparison also on the default one."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_campaign(campaign_text(speed, 30.0, 1, smooth=True, warmup_time=2.0,
                                           track=mesh)).cases[0]


def _lin(speed: float):
    case = _case(speed)
    return assemble(case.system), case.system.track


def _at_speed(lin, speed: float):
    return dataclasses.replace(lin, speed=speed, delays=lin.delays * lin.speed / speed)


def test_exp_moments_against_quadrature():
    """Both branches of E_p(z) = ∫_0^1 ξ^p e^{-izξ} dξ (series below |z| = 2, recursion
    above) against 200-point Gauss-Legendre."""
    z = np.array([0.0, 1e-6, 0.3, 1.99, 2.01, 7.0, -40.0, 300.0])
    x, w = np.polynomial.legendre.leggauss(200)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    ref = np.einsum("g,gp,zg->zp", w, x[:, None] ** np.arange(4),
                    np.exp(-1j * z[:, None] * x[None, :]))
    np.testing.assert_allclose(pp._exp_moments(z, 3), ref, rtol=0, atol=1e-13)


def test_cell_and_load_transform_against_the_mesh():
    """The cell's Bloch stiffness at κ = 0 is the assembled K folded over a bay (rigid
    translation carried by the ballast alone), and G(0) integrates the contact weights of
    :meth:`FEDiscreteTrack.contact_matrix` over the track (the thesis mesh: 5 cell DOFs)."""
    track = FEDiscreteTrack(**THESIS_MESH)
    cell = pp.BlochCell.from_track(track)
    assert cell.n_dof == 5 and list(cell.contact_dofs) == [0, 1, 3, 4]
    r = np.array([1.0, 0.0, 1.0, 1.0, 0.0])  # w, θ, z, w, θ: unit downward translation
    f = np.real(cell.dynamic_stiffness(np.zeros(1), 0.0)[0] @ r)
    np.testing.assert_allclose(f, [0.0, 0.0, track.k_ballast, 0.0, 0.0], atol=1e-3)
    x = np.linspace(0.0, track.length, 70 * 600 + 1)[1:-1]
    S = track.contact_matrix(x)
    k = track.n_sleepers // 2
    first = track.assemble().w_dofs[track.assemble().sleeper_nodes[k]]
    integral = np.trapezoid(S[first:first + 5], x, axis=1)
    np.testing.assert_allclose(np.real(cell.load_transform(np.zeros(1))[0]), integral,
                               atol=1e-6)


def test_static_mean_deflection_is_the_finite_mesh_bay_mean():
    """``A_i0,j0`` at c = 0 (the κ integral over the infinite periodic track) is the bay
    mean of the standing static deflection of the finite 42 m mesh (analysis.bay_average:
    a different mesh, solver and average)."""
    lin, track = _lin(40.0)
    cell = pp.BlochCell.from_track(track)
    a = lin.vehicle.wheel_x - 0.5 * (lin.vehicle.wheel_x.max() + lin.vehicle.wheel_x.min())
    mean = pp.static_mean_deflection(cell, a, lin.static_loads)
    br = bay_receptance(track, lin.vehicle.wheel_x, points=16)
    ref = br.weights @ br.static_deflection(lin.static_loads)
    np.testing.assert_allclose(mean, ref, rtol=1e-6)


def _frozen_hill(lin, track, harmonics: int) -> np.ndarray:
    """Force harmonic amplitudes (n = 1..N, n_w) of the harmonic balance with the frozen,
    static, phase-dependent receptance R(0; s) of the finite mesh: the exact steady state
    when the track responds quasi-statically (c -> 0)."""
    br = bay_receptance(track, lin.vehicle.wheel_x, points=24)
    R = np.real(br(np.zeros(1))[0])  # (n_s, nw, nw)
    N, nw, d = harmonics, lin.n_wheels, track.bay
    k = np.arange(-2 * N, 2 * N + 1)
    Rk = np.einsum("q,kq,qij->kij", br.weights,
                   np.exp(-2j * np.pi * k[:, None] * br.phases[None, :] / d), R)
    h = np.array([m for m in range(-N, N + 1) if m != 0])
    Rv = vehicle_receptance(lin, 2.0 * np.pi * lin.speed / d * h)
    A = np.zeros((h.size * nw, h.size * nw), dtype=complex)
    rhs = np.zeros(h.size * nw, dtype=complex)
    for r, m in enumerate(h):
        rhs[r * nw:(r + 1) * nw] = -Rk[m + 2 * N] @ lin.static_loads
        for s, n in enumerate(h):
            A[r * nw:(r + 1) * nw, s * nw:(s + 1) * nw] = Rk[m - n + 2 * N]
        A[r * nw:(r + 1) * nw, r * nw:(r + 1) * nw] += Rv[r] + np.diag(1.0 / lin.k_H)
    P = np.linalg.solve(A, rhs).reshape(h.size, nw)  # p_0 = 0: a two-wheel bogie
    return 2.0 * np.abs(P[N:])


def test_quasi_static_limit_is_the_frozen_receptance_harmonic_balance():
    """At 0.25 m/s (harmonics of 0.42 Hz) the track responds statically: the periodic
    solution equals the harmonic balance with the finite mesh's standing receptance
    R(0; s) (parametric coupling kept, track dynamics dropped) to 1e-4, and its moving-load
    deflection is the first-order model's equivalent irregularity (the standing static
    deflection's harmonics). What is left grows as n² (4e-5 at n = 5): the track's
    damping and inertia at n c / bay, which the frozen receptance drops."""
    lin, track = _lin(40.0)
    slow = _at_speed(lin, 0.25)
    N = 12
    # at rest the κ integrand decays only as |G|² ~ κ⁻⁴ (no ω⁻² of inertia): a wider range
    new = pp.periodic_sleeper_passing(slow, track, N, extra=32)
    ref = _frozen_hill(slow, track, N)
    for j, wheel in enumerate(new):
        amp = np.array(wheel.amplitudes)
        np.testing.assert_allclose(amp[:6], ref[:6, j], rtol=1e-4)
        assert wheel.rms == pytest.approx(np.sqrt(0.5 * np.sum(ref[:, j] ** 2)), rel=1e-4)
    first = sleeper_passing(slow, track, N)
    for a, b in zip(new, first, strict=True):
        np.testing.assert_allclose(a.irregularity[:4], b.irregularity[:4], rtol=1e-4)


def test_low_speed_agrees_with_the_first_order_model():
    """At 20 m/s the first-order model is within 0.3 % of the time domain (docs/model.md
    §8): the exact solution is within 1 % of it, and the force's mean is the static load
    (P_0 = 0 for the statically determinate bogie), with P_-n = conj(P_n)."""
    lin, track = _lin(20.0)
    new = pp.periodic_sleeper_passing(lin, track, 30)
    first = sleeper_passing(lin, track, 30)
    for a, b in zip(new, first, strict=True):
        assert a.rms == pytest.approx(b.rms, rel=0.01)
        assert a.frequency == b.frequency
    P, _, _ = pp.periodic_harmonics(lin, track, 10)
    assert np.max(np.abs(P[10])) < 1e-9 * np.max(np.abs(P))
    np.testing.assert_allclose(P[:10][::-1], np.conj(P[11:]), atol=1e-9 * np.abs(P).max())


def test_uniform_support_limit_has_no_sleeper_passing():
    """Sleepers ever closer (bay 0.6 m / 1, 2, 4, 8) with the support per metre kept (pads,
    sleepers, ballast scaled with the bay) and the speed scaled with the bay (the passing
    frequency stays at 66.7 Hz, below the track's resonances): the sleeper passing vanishes
    as the track tends to a uniformly supported rail. It halves with the bay: the second
    harmonic is the shape functions' missing in-element flexibility, O(element length)
    (docs/model.md §5.4, two elements per bay); the first harmonic of the deflection, the
    support's own discreteness, falls faster than the bay squared."""
    lin, _ = _lin(40.0)
    rms, first = [], []
    for div in (1, 2, 4, 8):
        b = 0.6 / div
        s = b / 0.6
        track = FEDiscreteTrack(**THESIS_MESH, bay=b, length=10 * b, record_margin=b,
                                k_pad=2.8e8 * s,
                                c_pad=3.0e4 * s, m_sleeper=250.0 * s, k_ballast=4.66e7 * s,
                                c_ballast=4.0e4 * s)
        wheels = pp.periodic_sleeper_passing(_at_speed(lin, 40.0 / div), track, 10)
        rms.append(max(w.rms for w in wheels))
        first.append(max(w.irregularity[0] for w in wheels))
    ratios = np.array(rms[1:]) / np.array(rms[:-1])
    assert np.all((ratios > 0.4) & (ratios < 0.6)), rms  # O(bay): the element size
    r1 = np.array(first[1:]) / np.array(first[:-1])
    assert np.all(r1 < 0.3), first  # the first harmonic O(bay²)


def test_truncation_convergence():
    """At 60 m/s: with N = 10 harmonics the κ quadrature (tolerances, panel width, points)
    is converged to 1e-8 and its range (±(N + 8) q_0) to 2e-5 (1e-6 at N = 20); from 2 kHz
    (N = 20) to 3 kHz (N = 30) the RMS changes by < 0.05 %, from 1 kHz (N = 10) by < 1 %."""
    lin, track = _lin(60.0)
    cell = pp.BlochCell.from_track(track)

    def rms(N, **kw):
        P, _, _ = pp.periodic_harmonics(lin, track, N, cell=cell, **kw)
        return np.sqrt(2.0 * np.sum(np.abs(P[N + 1:]) ** 2, axis=0))

    ref = rms(10)
    np.testing.assert_allclose(rms(10, tol=1e-9, rel_tol=1e-10, panel_width=1.0, points=12),
                               ref, rtol=1e-8)
    np.testing.assert_allclose(rms(10, extra=16), ref, rtol=5e-5)
    default = rms(pp.default_harmonics(60.0, 0.6))
    np.testing.assert_allclose(rms(30), default, rtol=5e-4)
    np.testing.assert_allclose(ref, default, rtol=1e-2)


def time_domain_and_periodic_rms(case) -> tuple[list[float], list[float]]:
    """The time domain's sleeper-passing RMS per wheel [N] of the smooth ``case`` (one
    realisation, seed 16) and the exact periodic prediction's."""
    from ensembles.runner import run_case

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_case(case, 16)
    new = pp.periodic_sleeper_passing(assemble(case.system), case.system.track)
    return list(res.summaries["rms"][0]), [w.rms for w in new]


@pytest.mark.parametrize("mesh", ["thesis", "default"])
def test_against_the_time_domain_smooth_run(mesh):
    """40 m/s, one smooth realisation (2 s warm-up, 30 m recorded; 10 s and 60 m change it
    by < 0.01 %). On the thesis mesh the periodic solution is within 0.5 % on both wheels
    (measured -0.09 % front, -0.12 % rear), where the first-order model is 3 % and 15 %
    off. On the default mesh (4 elements per bay with the interior flexibility) within
    1 % (measured -0.37 % / -0.35 %, and -0.39 / -0.36 % at 20 m/s, -0.38 / -0.39 % at
    60 m/s: the interior flexibility's harmonics decay only as k⁻², so the 2 kHz truncation
    loses 0.3 %, docs/model.md §5.4), where the first-order model is 18 % and 16 % off."""
    case = _case(40.0, THESIS_MESH if mesh == "thesis" else None)
    td, new = time_domain_and_periodic_rms(case)
    first = sleeper_passing(assemble(case.system), case.system.track)
    for j in range(2):
        assert new[j] == pytest.approx(td[j], rel=5e-3 if mesh == "thesis" else 1e-2)
    if mesh == "thesis":
        assert first[1].rms / td[1] - 1.0 > 0.1
    else:
        assert first[0].rms / td[0] - 1.0 < -0.1
