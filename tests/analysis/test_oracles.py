"""Closed-form oracles: Frýba / Warburton series, EN 1991-2 Annex C, HSLM-A, Jenkins P1/P2."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from analysis.oracles import (
    HSLM_A,
    en1991_dynamic_factor,
    en1991_phi_double_prime,
    en1991_phi_prime,
    fryba_impact_factor,
    fryba_impact_factor_detail,
    fryba_parameters,
    fryba_series_deflection,
    hslm_axle_positions,
    jenkins_p1_p2,
    midspan_normalised,
    warburton_deflection,
)

# Table 7.1 short span
L, EI, MU, P = 10.0, 210e9 * 0.014, 1.2e4, 1.0e5
F1 = (np.pi / (2 * L**2)) * np.sqrt(EI / MU)
V0 = 2 * P * L**3 / (np.pi**4 * EI)
W_STATIC = P * L**3 / (48 * EI)


def speed_for(alpha: float) -> float:
    return 2 * F1 * L * alpha


def printed_series(x, t, speed, terms):
    """docs/model.md §10 formula exactly as printed (valid for 0 <= vt <= L, α not an integer)."""
    omega = np.pi * speed / L
    alpha = speed / (2 * F1 * L)
    w = 0.0
    for j in range(1, terms + 1):
        wj = j**2 * (np.pi / L) ** 2 * np.sqrt(EI / MU)
        w = w + ((np.sin(j * omega * t) - alpha / j * np.sin(wj * t))
                 * np.sin(j * np.pi * x / L) / (j**2 * (j**2 - alpha**2)))
    return V0 * w


def test_parameters_alpha_is_omega_ratio():
    p = fryba_parameters(speed=40.0, span=L, EI=EI, mu=MU)
    assert p["f1"] == pytest.approx(7.775, abs=5e-4)  # thesis: 7.78 Hz
    assert p["alpha"] == pytest.approx(p["omega"] / p["omega1"], rel=1e-14)


def test_series_is_the_printed_formula_away_from_resonance():
    v = speed_for(0.37)
    x = np.array([1.3, 5.0, 8.1])[:, None]
    t = np.linspace(0, L / v, 57)[None, :]
    # the regularised evaluation is algebraically identical; the difference is rounding
    np.testing.assert_allclose(fryba_series_deflection(x, t, load=P, speed=v, span=L, EI=EI,
                                                       mu=MU, terms=40),
                               printed_series(x, t, v, 40), rtol=0, atol=1e-13 * V0)


@pytest.mark.parametrize("j", [1, 3])
def test_resonance_limit(j):
    # At α = j the j-th term of the printed formula is 0/0. L'Hôpital in α at fixed θ = ωt
    # (numerator sin jθ − (α/j) sin(j²θ/α), denominator j²(j² − α²)) gives
    # (sin jθ − jθ cos jθ)/(2j⁴) (docs/model.md §10). Check it numerically: the printed term at
    # α = j(1 ± δ) tends to it linearly in δ, and the implementation at α = j equals it.
    theta = np.linspace(0.05, np.pi, 40)
    limit = (np.sin(j * theta) - j * theta * np.cos(j * theta)) / (2 * j**4)

    def printed_term(alpha):
        return ((np.sin(j * theta) - alpha / j * np.sin(j * j * theta / alpha))
                / (j**2 * (j**2 - alpha**2)))

    errs = []
    for delta in (1e-3, 1e-4):
        for sgn in (1, -1):
            e = np.max(np.abs(printed_term(j * (1 + sgn * delta)) - limit))
            errs.append(e)
    scale = np.max(np.abs(limit))
    assert max(errs[:2]) < 1e-2 * scale          # δ = 1e-3: O(δ·θ) close
    assert max(errs[2:]) < 0.15 * max(errs[:2])  # linear convergence (ratio ≈ 0.1)
    # implementation at α = j exactly, mode j isolated through the modal amplitude
    from analysis.oracles import _normalised_modal_response
    q = _normalised_modal_response(theta, float(j), np.array([float(j)]))[:, 0]
    np.testing.assert_allclose(q, limit, rtol=0, atol=1e-14)


def test_free_vibration_against_modal_ode():
    # Independent check of the whole passage, departure included: integrate the modal
    # equations q̈ + ω_j² q = (2P/μL) sin(jπvt/L) (force on the span, 0 while off) with
    # solve_ivp (rtol 1e-10) for the first 5 modes and compare at mid-span.
    alpha = 1.3
    v = speed_for(alpha)
    T = L / v
    t_end = T + 2.0 / F1
    t = np.linspace(0, t_end, 801)
    modes = np.arange(1, 6)
    wj = modes**2 * (np.pi / L) ** 2 * np.sqrt(EI / MU)

    def rhs(tt, y):
        q, qd = y[:5], y[5:]
        f = (2 * P / (MU * L)) * np.sin(modes * np.pi * v * tt / L) * (tt <= T)
        return np.concatenate([qd, f - wj**2 * q])

    sol = solve_ivp(rhs, (0, t_end), np.zeros(10), t_eval=t, rtol=1e-10, atol=1e-16,
                    max_step=T / 400, method="DOP853")
    w_ode = np.sin(modes * np.pi / 2) @ sol.y[:5]
    w = fryba_series_deflection(L / 2, t, load=P, speed=v, span=L, EI=EI, mu=MU, terms=5)
    np.testing.assert_allclose(w, w_ode, rtol=0, atol=1e-7 * W_STATIC)
    assert np.max(np.abs(w[t > T])) > 0.3 * W_STATIC  # free vibration is really there


def test_before_arrival_and_slow_limit():
    v = speed_for(0.37)
    assert fryba_series_deflection(3.0, -0.1, load=P, speed=v, span=L, EI=EI, mu=MU) == 0.0
    # quasi-static crossing: force at mid-span gives PL³/48EI up to O(α) dynamics
    vs = speed_for(1e-3)
    w = fryba_series_deflection(L / 2, 0.5 * L / vs, load=P, speed=vs, span=L, EI=EI, mu=MU)
    assert w / W_STATIC == pytest.approx(1.0, abs=2e-3)
    assert fryba_impact_factor(0.01) == pytest.approx(1.0, abs=0.02)


def test_warburton_sqrt3_claim():
    # docs/model.md §10: single mode, α = 0.5: w/v0 = (4/3)(sin θ − ½ sin 2θ), max √3 at θ = 2π/3,
    # i.e. vt/L = 2/3. True with the v0 = 2PL³/(π⁴EI) normalisation; on PL³/48EI it is
    # √3·96/π⁴ = 1.7071.
    v = speed_for(0.5)
    t = np.linspace(0, L / v, 30001)
    w = warburton_deflection(L / 2, t, load=P, speed=v, span=L, EI=EI, mu=MU) / V0
    i = np.argmax(w)
    assert w[i] == pytest.approx(np.sqrt(3), rel=1e-8)  # sampled at dθ = π/30000
    assert v * t[i] / L == pytest.approx(2 / 3, abs=1e-4)
    d = fryba_impact_factor_detail(0.5, terms=1)
    assert d.value == pytest.approx(np.sqrt(3) * 96 / np.pi**4, rel=1e-10)
    assert d.theta == pytest.approx(2 * np.pi / 3, abs=1e-6)


def test_impact_factor_after_departure_single_mode_by_hand():
    # α = 2, single mode: at departure (θ = π) q/v0 = (0 − 2 sin(π/2))/(1 − 4) = 2/3 and
    # dq/dθ = (cos π − cos(π/2))/(1 − 4) = 1/3; free amplitude √((2/3)² + (α/3)²) = (2/3)√2,
    # larger than anything during the crossing; IF = (2√2/3)·96/π⁴ = 0.92917.
    d = fryba_impact_factor_detail(2.0, terms=1)
    assert d.after_departure
    assert d.value == pytest.approx(2 * np.sqrt(2) / 3 * 96 / np.pi**4, rel=1e-10)
    full = fryba_impact_factor_detail(2.0)
    assert full.after_departure and full.theta > np.pi


def test_impact_factor_alpha_one_is_reached_at_departure():
    # α = 1: every mode has zero velocity at θ = π and the higher modes zero displacement,
    # so the maximum is mode 1's π/2 (in v0) at departure, repeated every period after.
    d = fryba_impact_factor_detail(1.0)
    assert d.value == pytest.approx(np.pi / 2 * 96 / np.pi**4, rel=1e-9)
    assert d.theta == pytest.approx(np.pi) and not d.after_departure


def test_impact_factor_is_max_of_samples():
    # the refined maximum is never below a dense independent sampling, and within 1e-9 of it
    # (40 modes keep this fast; the 200-mode value differs from it by ~1e-6)
    for alpha in (0.1, 0.37, 1.3):
        th = np.linspace(0, np.pi + 2 * np.pi * alpha, 100001)
        sampled = midspan_normalised(th, alpha, terms=40).max()
        val = fryba_impact_factor(alpha, terms=40)
        assert val >= sampled - 1e-12
        assert val == pytest.approx(sampled, abs=1e-6)


def test_warburton_versus_fryba_ordering():
    # Thesis §7.2.1: "the Warburton series shows the smallest impact factor values for all
    # velocities" (10 m span, 5-60 m/s, α <= 0.39). What is true: on the thesis's 5 m/s grid
    # Frýba is above Warburton at every speed (smallest margin +0.0012 at 30 m/s), but not
    # at every α in between (α = 0.2: −0.0016), and it is below it for 0.5 <= α < 1.
    diff = {a: fryba_impact_factor(a) - fryba_impact_factor(a, terms=1)
            for a in (0.1, 0.2, 0.3, 0.5, 0.75)}
    assert diff[0.1] > 0 and diff[0.3] > 0
    assert diff[0.2] < 0 and diff[0.5] < 0 and diff[0.75] < 0


# ------------------------------------------------------------------ EN 1991-2 Annex C

def test_en1991_phi_prime_jump_at_K_076():
    # K = 0.76: 0.76/(1 − 0.76 + 0.76⁴) = 0.76/0.57362 = 1.324915; the constant is 1.325.
    n0, L_phi = 5.0, 10.0
    v_lim = 0.76 * 2 * L_phi * n0
    below = en1991_phi_prime(v_lim * (1 - 1e-12), L_phi, n0)
    at = en1991_phi_prime(v_lim, L_phi, n0)
    assert at == 1.325
    assert below == pytest.approx(0.76 / (1 - 0.76 + 0.76**4), rel=1e-9)
    assert at - below == pytest.approx(8.51e-5, abs=1e-7)  # the jump: +8.5e-5


def test_en1991_phi_double_prime_nonnegative_and_speed_factor():
    v = np.linspace(1, 120, 60)[:, None, None]
    Lp = np.linspace(1, 100, 50)[None, :, None]
    n0 = np.linspace(0.5, 30, 40)[None, None, :]
    assert np.all(en1991_phi_double_prime(v, Lp, n0) >= 0)
    # α = v/22 below 22 m/s: half the speed, half the value
    assert en1991_phi_double_prime(11.0, 5.0, 10.0) == pytest.approx(
        0.5 * en1991_phi_double_prime(22.0, 5.0, 10.0), rel=1e-12)
    assert en1991_phi_double_prime(30.0, 5.0, 10.0) == en1991_phi_double_prime(22.0, 5.0, 10.0)


def test_en1991_worked_example():
    # v = 30 m/s, L_Φ = 10 m, n0 = 7.78 Hz, by hand:
    # K = 30/(2·10·7.78) = 0.192802; K⁴ = 0.00138180; φ′ = 0.192802/0.808580 = 0.238445
    # α = 1 (v > 22); e^{-1} = 0.367879, e^{-0.25} = 0.778801, L_Φ n0/80 − 1 = −0.0275
    # φ″ = [56·0.367879 + 50·(−0.0275)·0.778801]/100 = (20.60125 − 1.07085)/100 = 0.195304
    # careful: 1 + 0.238445 + 0.097652 = 1.336097; standard: 1 + 0.238445 + 0.195304 = 1.433749
    assert en1991_phi_prime(30.0, 10.0, 7.78) == pytest.approx(0.238445, abs=1e-6)
    assert en1991_phi_double_prime(30.0, 10.0, 7.78) == pytest.approx(0.195304, abs=1e-6)
    assert en1991_dynamic_factor(30.0, 10.0, 7.78) == pytest.approx(1.336097, abs=1e-6)
    assert en1991_dynamic_factor(30.0, 10.0, 7.78, "standard") == pytest.approx(1.433749,
                                                                                 abs=1e-6)
    with pytest.raises(ValueError):
        en1991_dynamic_factor(30.0, 10.0, 7.78, "sloppy")
    with pytest.raises(ValueError):
        en1991_phi_prime(-1.0, 10.0, 7.78)


# ------------------------------------------------------------------ HSLM-A

def test_hslm_table_and_intermediate_axles():
    assert len(HSLM_A) == 10
    a2 = HSLM_A["A2"]
    assert (a2.coaches, a2.coach_length, a2.bogie_axle_spacing, a2.axle_force) == (
        17, 19.0, 3.5, 200e3)
    pos, F = hslm_axle_positions("A1", intermediate_only=True)
    assert pos.size == F.size == 2 * (18 + 1)
    np.testing.assert_allclose(pos[:4], [0.0, -2.0, -18.0, -20.0])
    assert np.all(np.diff(pos) < 0) and np.all(F == 170e3)
    np.testing.assert_allclose(pos[::2], -18.0 * np.arange(19))  # bogies D apart


def test_hslm_full_train_refused():
    with pytest.raises(NotImplementedError, match="power-car"):
        hslm_axle_positions("A3")
    with pytest.raises(KeyError):
        hslm_axle_positions("A11", intermediate_only=True)


# ------------------------------------------------------------------ Jenkins P1/P2

JK = dict(static_load=100e3, speed=40.0, joint_angle_total=0.01, unsprung_mass=1000.0,
          hertz_stiffness=1.5e9, track_mass_p1=100.0)


def test_jenkins_hand_calculation():
    # 2αc = 0.01·40 = 0.4 m/s
    # P1 − P0 = 0.4·√(1.5e9·100/(1 + 100/1000)) = 0.4·√1.363636e11 = 0.4·369274.7 = 147709.9 N
    # P2: √(1000/1245) = 0.896221; π·55.4e3/(4√(150e6·1245)) = 174044.2/1728583 = 0.100686;
    # √(150e6·1000) = 387298.3; P2 − P0 = 0.4·0.896221·0.899314·387298.3 = 124862.6 N
    P1, P2 = jenkins_p1_p2(**JK)
    assert P1 == pytest.approx(100e3 + 147709.9, abs=1.0)
    assert P2 == pytest.approx(100e3 + 124862.6, abs=1.0)


def test_jenkins_monotone_and_units():
    base = jenkins_p1_p2(**JK)
    for key in ("speed", "joint_angle_total", "unsprung_mass"):
        up = jenkins_p1_p2(**{**JK, key: JK[key] * 1.5})
        assert up[0] > base[0] and up[1] > base[1], key
    # increments are linear in 2α·c; zero angle gives the static load
    inc = jenkins_p1_p2(**{**JK, "speed": 80.0})
    np.testing.assert_allclose(np.subtract(inc, 100e3), 2 * np.subtract(base, 100e3),
                               rtol=1e-12)
    assert jenkins_p1_p2(**{**JK, "joint_angle_total": 0.0}) == (100e3, 100e3)
    # dimensional homogeneity: the thesis's units (kN, MN/m, kN s/m, kg) give kN
    kn = jenkins_p1_p2(static_load=100.0, speed=40.0, joint_angle_total=0.01,
                       unsprung_mass=1000.0, hertz_stiffness=1.5e3, track_mass_p1=100.0,
                       track_stiffness=150.0, track_damping=55.4)
    np.testing.assert_allclose(np.array(kn) * 1e3, base, rtol=1e-12)
    # P1 (stiff contact, light track mass) exceeds P2 for typical values
    assert base[0] > base[1] > 100e3
