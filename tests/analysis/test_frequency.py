"""Frequency domain: closed forms, limits, an independent derivation and thesis Table 4.2."""

import numpy as np
import pytest
from scipy import integrate

from analysis.frequency import frequency_response, predict, spectral_moments
from taichi_rail.contact import HertzContact, linear_hertz_stiffness
from taichi_rail.excitation import make_psd
from taichi_rail.system import System, assemble
from taichi_rail.tracks import BeamFDTrack, DiscreteMassTrack, RigidTrack
from taichi_rail.vehicles import Vehicle, Wheelset, vehicle_preset


def _wagon(speed=40.0, track=None, **kw):
    return System(vehicle_preset("flat-wagon", **kw), track or DiscreteMassTrack(),
                  HertzContact(), speed)


def test_one_dof_oscillator_closed_form():
    # A lone wheelset (mass m, no bodies) on its Hertz spring over a rigid rail:
    # m z'' + k (z - xi) = 0  ->  P/xi = k (Z - 1) = k m w² / (k - m w²).
    m = 1000.0
    veh = Vehicle("wheel", bodies=(), wheelsets=(Wheelset("w", m, 0.0),), suspensions=())
    system = System(veh, RigidTrack(), HertzContact(), 30.0)
    lin = assemble(system)
    k = lin.k_H[0]
    Om = np.geomspace(0.01, 50.0, 300)
    w = 30.0 * Om
    H = frequency_response(lin, system.track, Om).contact_force[:, 0]
    np.testing.assert_allclose(H, k * m * w**2 / (k - m * w**2), rtol=1e-10)


@pytest.mark.parametrize("name", ["loco-2dof", "flat-wagon", "bogie-ch6", "class-181"])
def test_low_frequency_limits(name):
    # omega -> 0: every displacement follows the profile, every contact force -> 0.
    system = System(vehicle_preset(name), DiscreteMassTrack(), HertzContact(), 20.0)
    lin = assemble(system)
    # At Omega = 1e-7 rad/m the wheel-delay phases are < 1e-6 rad and inertia forces are
    # ~ m (c Omega)² ~ 1e-7 N per m of irregularity.
    resp = frequency_response(lin, system.track, np.array([1e-7]))
    z = resp.vehicle[0]
    is_rot = np.array([lab.endswith("theta") for lab in resp.vehicle_labels])
    np.testing.assert_allclose(z[~is_rot], 1.0, atol=1e-5)
    np.testing.assert_allclose(z[is_rot], 0.0, atol=1e-5)
    np.testing.assert_allclose(resp.rail[0], 0.0, atol=1e-12)
    assert np.all(np.abs(resp.contact_force[0]) < 1e-3)


def test_front_rear_converge_as_delay_vanishes():
    Om = np.geomspace(0.01, np.pi / 5, 200)
    diffs = []
    for a in (2.6, 0.26, 0.026):
        system = _wagon(a=a, b=a)
        H = frequency_response(assemble(system), system.track, Om).contact_force
        diffs.append(np.max(np.abs(np.abs(H[:, 1]) - np.abs(H[:, 0])) / np.abs(H[:, 0])))
    assert diffs[0] > 0.1
    assert diffs[2] < diffs[1] < diffs[0]
    assert diffs[2] < 0.02


def test_flat_wagon_against_independent_derivation():
    """Matrices written out by hand in the thesis's relative coordinates.

    DOFs q = (x_c, theta_c, z_wf, z_wr, x_gf, x_gr) with z_w = x_g + xi - x_w (eq 4.1),
    downward positive, theta nose down, front axle at +a and rear at -b. Derived here from
    scratch (App. B has typos): with x_w = x_g + xi - z_w,
      body: m_c x_c'' + sum k_b (x_c ± arm·theta - x_w) = 0
      wheel: m_w x_w'' - k_b(body pt - x_w) + k_H(x_w - x_g - xi) = 0,  P = -k_H z_w
      rail:  m_g x_g'' + k_g x_g + c_g x_g' = k_H(x_w - x_g - xi) = -k_H z_w ... (force P on rail)
    Harmonic solution by direct assembly of that coordinate system.
    """
    mc, Ic, mw, kb, cb, a, b = 40770.0, 2.2e5, 1925.0, 3.6e6, 1.0e5, 2.6, 2.6
    mg, kg, cg = 119.0, 5.0e7, 2.0e5
    kH = float(linear_hertz_stiffness(218861.1))
    c = 40.0
    Om = np.geomspace(0.01, np.pi / 5, 120)
    out = np.zeros((Om.size, 2), complex)
    for i, W in enumerate(Om):
        w = c * W
        e = np.array([1.0, np.exp(-1j * w * (a + b) / c)])  # xi_f, xi_r
        s = 1j * w
        kc = kb + s * cb
        arm = np.array([a, -b])
        A = np.zeros((6, 6), complex)
        f = np.zeros(6, complex)
        # x_w,j = x_g,j + xi_j - z_wj
        # body bounce and pitch
        A[0, 0] = -w**2 * mc + 2 * kc
        A[0, 1] = kc * arm.sum()
        A[1, 0] = kc * arm.sum()
        A[1, 1] = -w**2 * Ic + kc * (arm**2).sum()
        for j in range(2):
            iz, ig = 2 + j, 4 + j
            # body eqs: - kc * x_w,j terms
            A[0, iz] += kc
            A[0, ig] += -kc
            f[0] += kc * e[j]
            A[1, iz] += kc * arm[j]
            A[1, ig] += -kc * arm[j]
            f[1] += kc * arm[j] * e[j]
            # wheel: -w² mw x_w - kc (x_c + arm theta - x_w) - kH z_w = 0   (P = -kH z_w up)
            A[iz, iz] = w**2 * mw - kc - kH
            A[iz, ig] = -w**2 * mw + kc
            A[iz, 0] = -kc
            A[iz, 1] = -kc * arm[j]
            f[iz] = (w**2 * mw - kc) * e[j]
            # rail: (-w² mg + kg + s cg) x_g = P = -kH z_w
            A[ig, ig] = -w**2 * mg + kg + s * cg
            A[ig, iz] = kH
        q = np.linalg.solve(A, f)
        out[i] = -kH * q[2:4]
    system = _wagon()
    ours = frequency_response(assemble(system), system.track, Om).contact_force
    np.testing.assert_allclose(ours, out, rtol=1e-9)


def test_monolithic_solve_equals_receptance_coupling():
    system = System(vehicle_preset("class-181"), DiscreteMassTrack(), HertzContact(), 50.0)
    lin = assemble(system)
    M, C, K, B, _ = lin.monolithic()
    Om = np.geomspace(0.01, 3.0, 50)
    resp = frequency_response(lin, system.track, Om)
    nv = lin.vehicle.n_dof
    for i, W in enumerate(Om):
        w = lin.speed * W
        e = np.exp(-1j * w * lin.delays)
        q = np.linalg.solve(K - w**2 * M + 1j * w * C, B @ (lin.k_H * e))
        P = lin.k_H * (q[lin.vehicle.wheel_dofs] - q[nv + lin.track.contact_dofs] - e)
        np.testing.assert_allclose(resp.contact_force[i], P, rtol=1e-8)
        np.testing.assert_allclose(resp.vehicle[i], q[:nv], rtol=1e-8, atol=1e-14)


def test_table_4_2_and_peak_probabilities():
    pred = predict(_wagon(), make_psd("fra-fryba", 4), exceedance=(3000.0, 100.0))
    f, r = pred.wheels
    # docs/model.md §9 tolerances: 0.5 % on sigma and moments, 2 % on the probabilities.
    assert f.std == pytest.approx(655.3, rel=0.005)
    assert r.std == pytest.approx(876.2, rel=0.005)
    assert (f.m0, f.m2, f.m4) == pytest.approx((429.442e3, 45.355e3, 6.934e3), rel=0.005)
    assert (r.m0, r.m2, r.m4) == pytest.approx((767.742e3, 85.125e3, 11.964e3), rel=0.005)
    assert f.p_first_peak_exceeds == pytest.approx(0.000912, rel=0.02)
    assert r.p_first_peak_exceeds == pytest.approx(0.089436, rel=0.02)


def test_moments_against_plain_quadrature():
    # Independent integration: scipy.quad per moment on Omega directly.
    system = System(vehicle_preset("loco-2dof", k_b=3e5), BeamFDTrack(), HertzContact(), 40.0)
    lin = assemble(system)
    psd = make_psd("fra-fryba", 2)
    ours = spectral_moments(lin, system.track, psd)[0]

    def sp(W):
        H = frequency_response(lin, system.track, np.array([W])).contact_force[0, 0]
        return abs(H) ** 2 * float(psd(W))

    for n, m in zip((0, 2, 4), ours, strict=True):
        ref, _ = integrate.quad(lambda W, n=n: W**n * sp(W), *psd.band, limit=500,
                                epsrel=1e-10, points=[0.01 * 1.001])
        assert m == pytest.approx(ref, rel=1e-6)


def test_variance_scales_with_track_class_on_beam():
    pa = predict(System(vehicle_preset("loco-2dof"), BeamFDTrack(), HertzContact(), 40.0),
                 make_psd("fra-fryba", 1))
    pb = predict(System(vehicle_preset("loco-2dof"), BeamFDTrack(), HertzContact(), 40.0),
                 make_psd("fra-fryba", 6))
    assert pa.wheels[0].m0 / pb.wheels[0].m0 == pytest.approx(15.53 / 0.98, rel=1e-7)


def test_beam_track_tends_to_discrete_mass_track_when_stiff():
    # A very stiff foundation makes both tracks nearly rigid: sigma_P agree within 1 %.
    psd = make_psd("fra-fryba", 4)
    veh = vehicle_preset("coach-2dof")
    s1 = predict(System(veh, BeamFDTrack(kappa=4e11, gamma=1e5), HertzContact(), 40.0), psd)
    s2 = predict(System(veh, RigidTrack(), HertzContact(), 40.0), psd)
    assert s1.wheels[0].std == pytest.approx(s2.wheels[0].std, rel=0.01)


def test_relative_displacement_gives_contact_force():
    # P = -k_H z_w with the thesis's relative coordinate z_w = u + xi - x_w (eq 3.2, 4.1).
    system = _wagon()
    lin = assemble(system)
    resp = frequency_response(lin, system.track, np.geomspace(0.01, 0.6, 20))
    np.testing.assert_allclose(resp.contact_force, -lin.k_H * resp.relative_displacement,
                               rtol=1e-9)


def _graded_reference(lin, track, psd, per=4000):
    """sqrt(m0) by Gauss-Legendre on a grid graded about every in-band resonance (spacing
    a small fraction of the half-power width zeta Omega_n there)."""
    from analysis.frequency import system_modes

    lo, hi = psd.band
    pts = [np.geomspace(lo, hi, 4001), [lo, hi]]
    for m in system_modes(lin, track, psd.band):
        h = m.zeta * 2 * np.pi * m.frequency / lin.speed
        t = np.arcsinh(max(m.route_frequency - lo, hi - m.route_frequency) / h)
        p = m.route_frequency + h * np.sinh(np.linspace(-t, t, per))
        pts.append(p[(p > lo) & (p < hi)])
    e = np.unique(np.concatenate(pts))
    xg, wg = np.polynomial.legendre.leggauss(6)
    mid, half = 0.5 * (e[1:] + e[:-1]), 0.5 * np.diff(e)
    Om = (mid[:, None] + half[:, None] * xg).ravel()
    S = np.abs(frequency_response(lin, track, Om).contact_force) ** 2 * psd(Om)[:, None]
    return np.sqrt(np.einsum("k,kw->w", (half[:, None] * wg).ravel(), S))


def test_a_lightly_damped_resonance_is_integrated_to_its_stationary_variance():
    """zeta = 1.7e-5 (c_b and c_g 1e-4 of the flat wagon's): the adaptive integral with the
    resonances as break points matches a graded-grid reference to 1e-10 (docs/model.md §8,
    "Lightly damped modes": measured to 1e-9 down to zeta = 1.7e-9)."""
    from analysis.frequency import system_modes

    psd = make_psd("fra-fryba", 4)
    system = _wagon(track=DiscreteMassTrack(c_g=20.0), c_b=10.0)
    lin = assemble(system)
    modes = system_modes(lin, system.track, psd.band)
    assert [round(m.frequency, 2) for m in modes] == [2.04, 2.28]
    assert modes[0].zeta == pytest.approx(1.674e-5, rel=1e-3)
    got = np.sqrt(spectral_moments(lin, system.track, psd)[:, 0])
    np.testing.assert_allclose(got, _graded_reference(lin, system.track, psd), rtol=1e-10)
    assert got[0] == pytest.approx(76495.4, rel=1e-6)


def test_an_undamped_mode_is_refused_by_predict():
    """c_b = c_g = 0: the body modes' zeta is round-off (< 1e-13); the integral diverges,
    so predict refuses the case (it returned 4.11e10 N after 170 s)."""
    from analysis.frequency import UNDAMPED_ZETA, system_modes, undamped_mode
    from taichi_rail.errors import ModelError

    psd = make_psd("fra-fryba", 4)
    system = _wagon(track=DiscreteMassTrack(c_g=0.0), c_b=0.0)
    lin = assemble(system)
    assert all(abs(m.zeta) < 1e-13 for m in system_modes(lin, system.track))
    mode = undamped_mode(lin, system.track, psd.band)
    assert mode is not None and mode.zeta <= UNDAMPED_ZETA
    with pytest.raises(ModelError, match="undamped mode: the mode at 2.2"):
        predict(system, psd)
    assert undamped_mode(assemble(_wagon()), DiscreteMassTrack(), psd.band) is None


def test_modes_on_the_infinite_beam_match_the_fd_matrices():
    """The vehicle on the infinite beam's contact impedance (iterated on the mode's
    frequency) has the zeta of the FD beam's monolithic eigenvalues: with c_b = 0 only the
    beam's gamma damps the body modes."""
    from analysis.frequency import system_modes

    psd = make_psd("fra-fryba", 4)
    system = _wagon(track=BeamFDTrack(), c_b=0.0)
    lin = assemble(system)
    inf = system_modes(lin, system.track, psd.band)
    fd = system_modes(lin, system.track, psd.band, receptance="matrices")
    assert len(inf) == len(fd) == 2
    for a, b in zip(inf, fd, strict=True):
        assert a.frequency == pytest.approx(b.frequency, rel=1e-3)
        assert a.zeta == pytest.approx(b.zeta, rel=5e-3)
    assert inf[0].zeta == pytest.approx(7.63e-4, rel=1e-2)


@pytest.mark.parametrize("track", [DiscreteMassTrack(), BeamFDTrack()],
                         ids=["discrete-masses", "beam-fd"])
def test_frequency_response_in_batches_is_the_same_to_the_bit(track, monkeypatch):
    """Frequencies solved in batches (FRF_BATCH_BYTES, which bounds the memory of a long
    train's prediction) give every FRF bit for bit: each frequency is solved on its own."""
    import analysis.frequency as fr

    lin = assemble(_wagon(track=track))
    Om = np.geomspace(0.05, 30.0, 37)
    whole = frequency_response(lin, track, Om, receptance="matrices" if track.model ==
                               "beam-fd" else "infinite")
    monkeypatch.setattr(fr, "FRF_BATCH_BYTES", 1)  # one frequency per batch
    batched = frequency_response(lin, track, Om, receptance="matrices" if track.model ==
                                 "beam-fd" else "infinite")
    for name in ("omega", "contact_force", "vehicle", "rail", "excitation", "track"):
        a, b = getattr(whole, name), getattr(batched, name)
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert whole.track is not None or track.model != "beam-fd"
