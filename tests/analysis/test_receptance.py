"""Tests for :mod:`analysis.receptance` (moving-load receptance of a rail on a Kelvin bed).

Convention under test: response ``e^{+i omega t}``, displacement positive downward, convected
coordinate ``x = X - c t`` with the load moving in ``+x``, and

    alpha(omega, x) = (1/2 pi) int e^{i k x} dk / (EI k^4 - mu (omega - c k)^2
                                                   + i gamma (omega - c k) + kappa).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from analysis.receptance import (
    ReceptanceError,
    characteristic_wavenumber,
    critical_speed,
    fryba_damping_ratio,
    fryba_speed_ratio,
    hetenyi_deflection,
    hetenyi_moment,
    moving_load_receptance,
    receptance_matrix,
    steady_moving_load_deflection,
    wavenumber_roots,
)

DEFAULT = {"EI": 4.5e6, "mu": 119.0, "kappa": 4.0e7, "gamma": 1.2e5}
STIFF = {"EI": 6.4e6, "mu": 119.0, "kappa": 1.0e8, "gamma": 1.2e5}


# --------------------------------------------------------------------------------------
# Independent slow reference: direct numerical wavenumber integration (tests only).
# --------------------------------------------------------------------------------------
def _reference_receptance(
    omega: float, x: float, *, speed: float, EI: float, mu: float, kappa: float, gamma: float
) -> complex:
    """alpha(omega, x) by numerical quadrature of the wavenumber integral.

    With s = k / lambda, f(s) = kappa / D(lambda s) (dimensionless, O(1)) and xi = lambda x,

        alpha = lambda / (2 pi kappa) int_0^inf [cos(s xi) A(s) + i sin(s xi) B(s)] ds,
        A = f(s) + f(-s),  B = f(s) - f(-s).

    [0, S] is integrated with plain adaptive quadrature (QAGS) on pieces split at the real
    parts of the poles (found here independently with np.roots); [S, inf) with QUADPACK's Fourier
    integrator QAWF (weight='cos'/'sin'), or plain quad on the infinite range when x = 0.
    """
    lam = (kappa / (4.0 * EI)) ** 0.25
    xi = lam * x

    def f(s: float) -> complex:
        k = lam * s
        v = omega - speed * k
        return kappa / (EI * k**4 - mu * v**2 + 1j * gamma * v + kappa)

    def a_fun(s: float) -> complex:
        return f(s) + f(-s)

    def b_fun(s: float) -> complex:
        return f(s) - f(-s)

    coeffs = [
        EI,
        0.0,
        -mu * speed**2,
        speed * (2 * mu * omega - 1j * gamma),
        kappa - mu * omega**2 + 1j * gamma * omega,
    ]
    poles = np.abs(np.roots(coeffs).real) / lam
    s_max = max(20.0, 4.0 * float(poles.max()))
    # Roots come in pairs with Re k of equal magnitude: merge breakpoints that coincide to
    # round-off (a sliver interval of width ~1e-16 upsets QUADPACK).
    points = sorted({round(float(p), 9) for p in poles if 1e-9 < p < s_max})
    opts = {"epsabs": 1e-13, "epsrel": 1e-12, "limit": 1000}

    def re_part(s: float) -> float:
        return math.cos(s * xi) * a_fun(s).real - math.sin(s * xi) * b_fun(s).imag

    def im_part(s: float) -> float:
        return math.cos(s * xi) * a_fun(s).imag + math.sin(s * xi) * b_fun(s).real

    edges = [0.0, *points, s_max]
    re = sum(
        integrate.quad(re_part, a, b, **opts)[0] for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    im = sum(
        integrate.quad(im_part, a, b, **opts)[0] for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    if xi == 0.0:
        re += integrate.quad(lambda s: a_fun(s).real, s_max, np.inf, **opts)[0]
        im += integrate.quad(lambda s: a_fun(s).imag, s_max, np.inf, **opts)[0]
    else:
        tail = {"epsabs": 1e-13, "limlst": 200}
        w = abs(xi)
        sgn = math.copysign(1.0, xi)  # sin(s xi) = sgn * sin(s |xi|)
        re += integrate.quad(lambda s: a_fun(s).real, s_max, np.inf, weight="cos", wvar=w, **tail)[
            0
        ]
        re -= (
            sgn
            * integrate.quad(lambda s: b_fun(s).imag, s_max, np.inf, weight="sin", wvar=w, **tail)[
                0
            ]
        )
        im += integrate.quad(lambda s: a_fun(s).imag, s_max, np.inf, weight="cos", wvar=w, **tail)[
            0
        ]
        im += (
            sgn
            * integrate.quad(lambda s: b_fun(s).real, s_max, np.inf, weight="sin", wvar=w, **tail)[
                0
            ]
        )
    return lam / (2.0 * math.pi * kappa) * complex(re, im)


# --------------------------------------------------------------------------------------
# Static limit and Hetényi
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("beam", [DEFAULT, STIFF], ids=["default", "stiff"])
def test_static_receptance_equals_hetenyi(beam: dict[str, float]) -> None:
    load = 1.0e5
    lam = characteristic_wavenumber(beam["EI"], beam["kappa"])
    # lambda x chosen away from the zeros of the Hetényi bowl (lambda |x| = 3 pi / 4 + n pi),
    # so a pointwise relative error is meaningful.
    x = np.array([-6.0, -3.6, -0.9, -0.06, 0.0, 0.06, 0.5, 1.3, 3.0, 5.2]) / lam
    w_res = load * moving_load_receptance(0.0, x, speed=0.0, **beam)
    w_het = hetenyi_deflection(x, load=load, EI=beam["EI"], kappa=beam["kappa"])
    assert np.all(np.abs(w_het) > 1e-4 * abs(w_het[4]))
    # 1e-10: both are closed forms; the residue route loses only a few ulps in the companion
    # eigen-solve (polished by Newton) and in summing two residues.
    np.testing.assert_allclose(w_res.real, w_het, rtol=1e-10, atol=0.0)
    # Imaginary part of a static, non-moving load vanishes up to round-off of the residues.
    assert np.max(np.abs(w_res.imag)) <= 1e-12 * abs(w_het[4])


def test_point_receptance_low_frequency_low_speed_limit() -> None:
    lam = characteristic_wavenumber(DEFAULT["EI"], DEFAULT["kappa"])
    target = lam / (2.0 * DEFAULT["kappa"])
    alpha = moving_load_receptance(1e-6, 0.0, speed=1e-6, **DEFAULT)
    # 1e-7: the first-order deviations from the static value are O(gamma omega / kappa)
    # ~ 3e-9 and O(gamma c lambda / kappa) ~ 4e-9 here; 1e-7 leaves room and still tests
    # the limit (the damping terms alone are 3e-6 relative at omega = c = 1e-3).
    assert abs(alpha - target) <= 1e-7 * target
    # ... and the deviation shrinks as omega, c -> 0 (the limit is approached, not just hit).
    errs = [
        abs(moving_load_receptance(e, 0.0, speed=e, **DEFAULT) - target) for e in (1.0, 0.1, 0.01)
    ]
    assert errs[0] > errs[1] > errs[2]


def test_hetenyi_moment_consistent_with_deflection() -> None:
    load, EI, kappa = 1.0e5, DEFAULT["EI"], DEFAULT["kappa"]
    lam = characteristic_wavenumber(EI, kappa)
    assert hetenyi_moment(0.0, load=load, EI=EI, kappa=kappa) == pytest.approx(
        load / (4 * lam), rel=1e-14
    )
    x = np.array([-3.0, -1.2, -0.4, 0.3, 0.9, 2.5])
    h = 1e-3
    w = [hetenyi_deflection(x + d, load=load, EI=EI, kappa=kappa) for d in (-h, 0.0, h)]
    curvature = (w[0] - 2 * w[1] + w[2]) / h**2
    # M = -EI w''; central differences with h = 1 mm have truncation error
    # ~ (lambda h)^2 / 12 ~ 1e-7 relative, round-off ~ eps * w / (h^2 w'') ~ 1e-9: use 1e-5
    # relative to the peak moment.
    m = hetenyi_moment(x, load=load, EI=EI, kappa=kappa)
    np.testing.assert_allclose(-EI * curvature, m, rtol=0.0, atol=1e-5 * load / (4 * lam))
    # Vertical equilibrium: the foundation carries the load, int kappa w dx = P.
    total = integrate.quad(
        lambda s: kappa * float(hetenyi_deflection(s, load=load, EI=EI, kappa=kappa)),
        -np.inf,
        np.inf,
        epsabs=0.0,
        epsrel=1e-12,
    )[0]
    assert total == pytest.approx(load, rel=1e-9)  # quad's requested accuracy is 1e-12


# --------------------------------------------------------------------------------------
# Residue result vs direct wavenumber integration
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [20.0, 60.0, 120.0])
@pytest.mark.parametrize("omega", [0.0, 50.0, 500.0])
@pytest.mark.parametrize("x", [-1.7, 0.0, 0.8])
def test_residue_matches_wavenumber_quadrature(speed: float, omega: float, x: float) -> None:
    alpha = complex(moving_load_receptance(omega, x, speed=speed, **DEFAULT))
    ref = _reference_receptance(omega, x, speed=speed, **DEFAULT)
    # 1e-6 relative: the quadrature is asked for ~1e-12 on an O(1) integrand, but QAWF's
    # extrapolation on the tail is less tight; 1e-6 still resolves any sign/branch error,
    # which would show up as O(1) differences.
    assert abs(alpha - ref) <= 1e-6 * abs(ref)


@pytest.mark.parametrize(
    "speed,omega,x", [(60.0, 300.0, -0.9), (120.0, 50.0, 1.3), (200.0, 0.0, -0.4)]
)
def test_residue_matches_quadrature_light_damping(speed: float, omega: float, x: float) -> None:
    beam = dict(DEFAULT, gamma=1.2e4)  # beta ~ 0.087: sharper poles near the real axis
    alpha = complex(moving_load_receptance(omega, x, speed=speed, **beam))
    ref = _reference_receptance(omega, x, speed=speed, **beam)
    assert abs(alpha - ref) <= 1e-6 * abs(ref)  # same reasoning as the heavily damped case


# --------------------------------------------------------------------------------------
# Branch consistency, symmetry, reciprocity
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed,omega", [(0.0, 0.0), (60.0, 0.0), (60.0, 400.0), (120.0, 1500.0)])
def test_upper_and_lower_contours_agree_at_x0(speed: float, omega: float) -> None:
    k = wavenumber_roots(omega, speed=speed, **DEFAULT)
    assert np.all(k[:2].imag > 0) and np.all(k[2:].imag < 0)
    EI, mu, gamma = DEFAULT["EI"], DEFAULT["mu"], DEFAULT["gamma"]
    dprime = 4 * EI * k**3 - 2 * mu * speed**2 * k + speed * (2 * mu * omega - 1j * gamma)
    upper = 1j * np.sum(1.0 / dprime[:2])
    lower = -1j * np.sum(1.0 / dprime[2:])
    # The four residues of 1/D sum to zero exactly; round-off in four O(|upper|) terms.
    assert abs(upper - lower) <= 1e-12 * abs(upper)
    a0 = moving_load_receptance(omega, 0.0, speed=speed, **DEFAULT)
    assert abs(a0 - upper) <= 1e-14 * abs(upper)  # same arithmetic, up to ulps
    # Continuity across x = 0 (the x > 0 and x < 0 branches use different roots).
    ap, am = moving_load_receptance(omega, [1e-12, -1e-12], speed=speed, **DEFAULT)
    assert abs(ap - am) <= 1e-10 * abs(a0)  # slope * 2e-12 m is far below this


def test_symmetry_without_speed() -> None:
    omega = np.array([0.0, 30.0, 300.0, 900.0, 2500.0])[:, None]
    x = np.array([0.1, 0.7, 1.9, 4.2])[None, :]
    ap = moving_load_receptance(omega, x, speed=0.0, **DEFAULT)
    am = moving_load_receptance(omega, -x, speed=0.0, **DEFAULT)
    # c = 0: D(k) is even in k, so alpha is even in x; the two branches use different
    # roots, agreement to round-off (scale: the point receptance).
    scale = np.abs(moving_load_receptance(omega, 0.0, speed=0.0, **DEFAULT))
    assert np.all(np.abs(ap - am) <= 1e-12 * scale)


@pytest.mark.parametrize("speed", [20.0, 60.0, 120.0, 300.0])
def test_reciprocity_speed_reversal(speed: float) -> None:
    omega = np.array([0.0, 50.0, 500.0, 2000.0])[:, None]
    x = np.array([-3.0, -0.6, 0.0, 0.6, 3.0])[None, :]
    a_fwd = moving_load_receptance(omega, x, speed=speed, **DEFAULT)
    a_rev = moving_load_receptance(omega, -x, speed=-speed, **DEFAULT)
    # D_c(k) = D_{-c}(-k) exactly, so alpha_c(w, x) = alpha_{-c}(w, -x); round-off only.
    scale = np.abs(moving_load_receptance(omega, 0.0, speed=speed, **DEFAULT))
    assert np.all(np.abs(a_fwd - a_rev) <= 1e-12 * scale)
    # And it is not trivially symmetric in x for c != 0 (the check above has teeth).
    a_mirror = moving_load_receptance(omega, -x, speed=speed, **DEFAULT)
    assert np.max(np.abs(a_fwd - a_mirror) / scale) > 1e-3


# --------------------------------------------------------------------------------------
# Physics: lag, dissipation, steady deflection
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [20.0, 60.0, 120.0])
def test_damped_bowl_lags_behind_moving_load(speed: float) -> None:
    x = np.linspace(-3.0, 3.0, 6001)
    w = steady_moving_load_deflection(x, load=1.0e5, speed=speed, **DEFAULT)
    x_max = x[np.argmax(w)]
    assert x_max < 0.0  # maximum behind the load (the load moves to +x)
    # and, within the main bowl (|x| < 0.8 m ~ 1/lambda), the deflection behind exceeds the
    # deflection ahead at equal distance
    behind, ahead = w[x < 0][::-1][:800], w[x > 0][:800]
    assert np.all(behind > ahead)


def test_no_lag_without_damping() -> None:
    x = np.linspace(-3.0, 3.0, 6001)
    w = steady_moving_load_deflection(x, load=1.0e5, speed=120.0, **dict(DEFAULT, gamma=0.0))
    assert x[np.argmax(w)] == 0.0  # undamped, subcritical: symmetric bowl centred on load


@pytest.mark.parametrize("speed", [0.0, 60.0, 120.0])
def test_constant_load_receptance_is_real(speed: float) -> None:
    x = np.linspace(-6.0, 6.0, 241)
    alpha = moving_load_receptance(0.0, x, speed=speed, **DEFAULT)
    # D(-k) = conj D(k) for omega = 0, so alpha(0, x) is real; residual is round-off.
    assert np.max(np.abs(alpha.imag)) <= 1e-12 * np.max(np.abs(alpha.real))
    w = steady_moving_load_deflection(x, load=2.0e5, speed=speed, **DEFAULT)
    np.testing.assert_array_equal(w, 2.0e5 * alpha.real)
    if speed == 0.0:
        het = hetenyi_deflection(x, load=2.0e5, EI=DEFAULT["EI"], kappa=DEFAULT["kappa"])
        # 1e-10 of the peak: same closed-form agreement as the Hetényi test.
        np.testing.assert_allclose(w, het, rtol=0.0, atol=1e-10 * het.max())


def test_point_receptance_dissipates_energy() -> None:
    # Response ~ e^{+i omega t}: mean power into the rail is -(omega/2)|P|^2 Im alpha(omega, 0),
    # which must be > 0 with gamma > 0, hence Im alpha < 0.
    omega = np.linspace(1.0, 5000.0, 400)
    alpha = moving_load_receptance(omega, 0.0, speed=0.0, **DEFAULT)
    assert np.all(alpha.imag < 0.0)
    # Also for the stiffer, lightly damped beam.
    alpha = moving_load_receptance(omega, 0.0, speed=0.0, **dict(STIFF, gamma=1.0e3))
    assert np.all(alpha.imag < 0.0)


# --------------------------------------------------------------------------------------
# Undamped case
# --------------------------------------------------------------------------------------
def test_undamped_below_cut_on_is_real_and_matches_softened_hetenyi() -> None:
    beam = dict(DEFAULT, gamma=0.0)
    cut_on = math.sqrt(beam["kappa"] / beam["mu"])
    omega = np.array([0.0, 100.0, 300.0, 0.9 * cut_on])
    k = wavenumber_roots(omega, speed=0.0, **beam)
    assert np.all(np.abs(k.imag) > 1e-3 * np.abs(k))  # genuinely complex roots
    x = np.array([-2.0, -0.3, 0.0, 0.5, 1.4])
    alpha = moving_load_receptance(omega[:, None], x[None, :], speed=0.0, **beam)
    assert np.all(np.isfinite(alpha))
    scale = np.abs(alpha[:, 2:3])
    assert np.all(np.abs(alpha.imag) <= 1e-12 * scale)  # no dissipation: real up to round-off
    # c = 0, gamma = 0: D = EI k^4 + (kappa - mu omega^2): Hetényi with a softened bed.
    for i, om in enumerate(omega):
        soft = beam["kappa"] - beam["mu"] * om**2
        het = hetenyi_deflection(x, load=1.0, EI=beam["EI"], kappa=soft)
        # 1e-10 of the point value: closed form vs residues, as in the static Hetényi test
        # (absolute on the bowl scale, so zeros of the bowl need no special care).
        np.testing.assert_allclose(alpha[i].real, het, rtol=0.0, atol=1e-10 * het[2])


def test_undamped_above_cut_on_raises() -> None:
    beam = dict(DEFAULT, gamma=0.0)
    cut_on = math.sqrt(beam["kappa"] / beam["mu"])
    with pytest.raises(ReceptanceError, match=r"omega = 700\.0.*gamma > 0"):
        moving_load_receptance([100.0, 700.0], 0.0, speed=0.0, **beam)
    with pytest.raises(ReceptanceError):
        moving_load_receptance(1.2 * cut_on, 0.3, speed=0.0, **beam)
    assert issubclass(ReceptanceError, ValueError)


def test_undamped_supercritical_speed_raises() -> None:
    beam = dict(DEFAULT, gamma=0.0)
    c_cr = critical_speed(beam["EI"], beam["mu"], beam["kappa"])
    moving_load_receptance(0.0, 0.0, speed=0.8 * c_cr, **beam)  # subcritical: fine
    with pytest.raises(ReceptanceError, match="radiat"):
        moving_load_receptance(0.0, 0.0, speed=1.1 * c_cr, **beam)
    # With damping the supercritical case is well defined.
    a = moving_load_receptance(0.0, 0.0, speed=1.1 * c_cr, **DEFAULT)
    assert np.isfinite(a)


# --------------------------------------------------------------------------------------
# Receptance matrix, broadcasting
# --------------------------------------------------------------------------------------
def test_receptance_matrix_shapes_and_entries() -> None:
    positions = np.array([17.5, 15.0, 2.5, 0.0])  # leading wheel first (largest x)
    n = positions.size
    r0 = receptance_matrix(120.0, positions, speed=60.0, **DEFAULT)
    assert r0.shape == (n, n) and r0.dtype == np.complex128
    omega = np.linspace(0.0, 2000.0, 7)
    r = receptance_matrix(omega, positions, speed=60.0, **DEFAULT)
    assert r.shape == (omega.size, n, n)
    point = moving_load_receptance(omega, 0.0, speed=60.0, **DEFAULT)
    for i in range(n):
        np.testing.assert_allclose(r[:, i, i], point, rtol=1e-14)  # same arithmetic
    for i in range(n):
        for j in range(n):
            expect = moving_load_receptance(
                omega, positions[i] - positions[j], speed=60.0, **DEFAULT
            )
            np.testing.assert_allclose(r[:, i, j], expect, rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(
        receptance_matrix(omega[2], positions, speed=60.0, **DEFAULT), r[2], rtol=1e-13, atol=0.0
    )
    with pytest.raises(ValueError):
        receptance_matrix(omega[:, None], positions, speed=60.0, **DEFAULT)


def test_broadcasting_matches_scalar_calls() -> None:
    omega = np.array([0.0, 40.0, 400.0])[:, None]
    x = np.array([-1.0, 0.0, 0.5, 2.0])[None, :]
    a = moving_load_receptance(omega, x, speed=80.0, **DEFAULT)
    assert a.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            s = moving_load_receptance(float(omega[i, 0]), float(x[0, j]), speed=80.0, **DEFAULT)
            assert s.shape == ()
            assert abs(a[i, j] - s) <= 1e-14 * abs(s)


# --------------------------------------------------------------------------------------
# Scalar parameters
# --------------------------------------------------------------------------------------
def test_fryba_parameters_and_scales() -> None:
    EI, mu, kappa, gamma = DEFAULT["EI"], DEFAULT["mu"], DEFAULT["kappa"], DEFAULT["gamma"]
    # 0.1 %: the reference value 0.8697 is quoted to four digits.
    assert fryba_damping_ratio(mu, kappa, gamma) == pytest.approx(0.8697, rel=1e-3)
    lam = characteristic_wavenumber(EI, kappa)
    assert lam == pytest.approx((kappa / (4 * EI)) ** 0.25, rel=1e-15)
    c_cr = critical_speed(EI, mu, kappa)
    # alpha = c / (2 lambda) sqrt(mu/EI) is identically c / c_cr (algebra; round-off only).
    assert fryba_speed_ratio(100.0, EI, mu, kappa) == pytest.approx(100.0 / c_cr, rel=1e-14)
    assert fryba_speed_ratio(c_cr, EI, mu, kappa) == pytest.approx(1.0, rel=1e-14)


def test_invalid_parameters_rejected() -> None:
    with pytest.raises(ValueError, match="EI"):
        moving_load_receptance(0.0, 0.0, speed=0.0, **dict(DEFAULT, EI=-1.0))
    with pytest.raises(ValueError, match="gamma"):
        moving_load_receptance(0.0, 0.0, speed=0.0, **dict(DEFAULT, gamma=-1.0))
    with pytest.raises(ValueError, match="speed"):
        moving_load_receptance(0.0, 0.0, speed=float("nan"), **DEFAULT)


@pytest.mark.parametrize("speed", [45.0, 90.0, 300.0])
def test_steady_moving_load_deflection_against_quadrature(speed: float) -> None:
    """The moving-load oracle (beam-fd under a constant moving force) checked
    independently of the residues: w(x) = (P / pi) int_0^inf Re[e^{ikx} / D(k)] dk with
    D(k) = EI k^4 - mu c^2 k^2 - i gamma c k + kappa (D(-k) = conj D(k) at omega = 0), by
    adaptive quadrature to k = 400 lambda (the tail beyond is below 1e-9 of the peak:
    |1/D| ~ 1/(EI k^4)). Agreement 1e-7 of the peak (quadrature tolerance)."""
    b = DEFAULT
    lam = (b["kappa"] / (4.0 * b["EI"])) ** 0.25
    load = 1.0e5

    def integrand(k: float, x: float) -> float:
        D = b["EI"] * k**4 - b["mu"] * speed**2 * k**2 - 1j * b["gamma"] * speed * k + b["kappa"]
        return (np.exp(1j * k * x) / D).real

    xs = np.array([-1.5, -0.4, 0.0, 0.3, 1.2])
    quad = np.array([load / math.pi * integrate.quad(integrand, 0.0, 400.0 * lam, args=(x,),
                                                     limit=2000, epsabs=1e-16,
                                                     epsrel=1e-11)[0] for x in xs])
    w = steady_moving_load_deflection(xs, load=load, speed=speed, **b)
    peak = np.max(np.abs(w))
    np.testing.assert_allclose(w, quad, rtol=0.0, atol=1e-7 * peak)
    if speed < 100.0:  # the damped bowl is not Hetényi's: the check has teeth
        het = hetenyi_deflection(0.0, load=load, EI=b["EI"], kappa=b["kappa"])
        assert abs(w[2] / het - 1.0) > 3e-3
