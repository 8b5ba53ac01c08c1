"""Simply supported FE bridge beam (docs/model.md §5.5, thesis §7.2.1) vs closed forms and Frýba."""

import numpy as np
import pytest
from scipy.linalg import eigh

from analysis.oracles import fryba_impact_factor, fryba_series_deflection
from taichi_rail.errors import ModelError
from taichi_rail.tracks.bridge import BridgeTrack

P = 1.0e5


def closed_f1(b: BridgeTrack) -> float:
    return np.pi / (2 * b.span**2) * np.sqrt(b.EI / b.mu)


def closed_influence(b: BridgeTrack, x):
    """Mid-span deflection [m/N] of a simply supported beam for a unit force at x:
    a(3L²/4 − a²)/(12EI), a = min(x, L − x)."""
    a = np.minimum(x, b.span - x)
    return a * (3 * b.span**2 / 4 - a**2) / (12 * b.EI)


# ------------------------------------------------------------------ description

def test_defaults_and_validation():
    b = BridgeTrack()
    assert b.model == "bridge" and b.n_dof == 48
    assert set(BridgeTrack.PARAMETERS) == set(b.parameters())
    with pytest.raises(ModelError):
        BridgeTrack(with_track=True, k_pad=-1.0)
    with pytest.raises(ModelError):
        BridgeTrack(elements=1)
    with pytest.raises(ModelError):
        BridgeTrack(damping_ratio=1.2)
    with pytest.raises(ModelError):
        BridgeTrack.from_parameters(sleepers=3)
    with pytest.raises(ModelError):
        b.shape_functions(10.5)
    assert not b.has_matrices  # fixed mesh: no co-moving matrices


@pytest.mark.parametrize("span, I", [(10.0, 0.014), (35.0, 0.514), (70.0, 3.214)])
def test_fundamental_frequency(span, I):
    b = BridgeTrack(span=span, I=I)
    f = b.natural_frequencies(3)
    # consistent-mass cubic elements converge as h⁴ from above; 24 elements: 2e-7 in mode 1
    np.testing.assert_allclose(f, closed_f1(b) * np.array([1, 4, 9]), rtol=1e-3)
    if span == 10.0:
        assert f[0] == pytest.approx(7.78, abs=5e-3)  # thesis Table 7.1 / §7.2.1


def test_rayleigh_damping_ratio_in_modes_1_and_2():
    b = BridgeTrack(damping_ratio=0.02)
    M, C, K = b.fe_matrices()
    w2, V = eigh(K, M)
    w = np.sqrt(w2)
    zeta = np.einsum("ij,ik,kj->j", V, C, V) / (2 * w)  # V is M-orthonormal
    # rtol: rounding of the generalised eigenproblem (measured 1.6e-10)
    np.testing.assert_allclose(zeta[:2], 0.02, rtol=1e-8)
    assert zeta[2] > 0.02  # stiffness-proportional part grows with frequency
    assert np.all(BridgeTrack().fe_matrices()[1] == 0)


# ------------------------------------------------------------------ static

def test_static_central_load_exact():
    b = BridgeTrack()
    _, _, K = b.fe_matrices()
    u = np.linalg.solve(K, P * b.shape_vector(b.span / 2))
    dw, ww = b.midspan_weights()
    dm, wm = b.midspan_moment_weights()
    # cubic elements are exact for point loads at nodes: only rounding remains
    assert ww @ u[dw] == pytest.approx(P * b.span**3 / (48 * b.EI), rel=1e-10)
    assert wm @ u[dm] == pytest.approx(P * b.span / 4, rel=1e-10)
    # off-centre nodal load: M_mid = P a / 2 (a <= L/2)
    a = 2.5
    u = np.linalg.solve(K, P * b.shape_vector(a))
    assert wm @ u[dm] == pytest.approx(P * a / 2, rel=1e-10)


def test_influence_line_off_node():
    b = BridgeTrack()
    x = np.array([0.0, 0.37, 1.234, 3.3, 4.9, 5.0, 6.01, 7.77, 9.99, 10.0])
    # Hermite cubics give exact nodal values for any consistent load (Tong 1969) and
    # mid-span is a node for 24 elements, so the FE influence line is exact to rounding
    np.testing.assert_allclose(b.static_midspan_influence(x), closed_influence(b, x),
                               rtol=1e-9, atol=1e-22)
    # 7 elements: mid-span lies inside element 3; the FE value there is exact unless the
    # load is in the same element (the exact solution has a kink inside it)
    b7 = BridgeTrack(elements=7)
    x_same = np.array([4.5, 5.2, 5.6])
    np.testing.assert_allclose(b7.static_midspan_influence(x_same),
                               closed_influence(b7, x_same), rtol=1e-3)
    np.testing.assert_allclose(b7.static_midspan_influence(1.234),
                               closed_influence(b7, 1.234), rtol=1e-9)
    assert b.static_midspan_influence(-1.0) == 0.0 and b.static_midspan_influence(11.0) == 0.0


def test_static_max_over_positions():
    b = BridgeTrack()
    assert b.static_midspan_max([0.0], [P]) == pytest.approx(P * b.span**3 / (48 * b.EI),
                                                              rel=1e-10)
    # class 181 axle group (docs/model.md §4: semi bogie-centre 3.429 m, semi axle spacing 1.235 m)
    pos = np.array([0.0, -2.47, -6.858, -9.328])
    F = np.full(4, 159.3e3)
    smax = b.static_midspan_max(pos, F)
    s = np.linspace(0, b.span + 9.328, 400001)  # brute force on the closed form, ds = 5e-5 m
    x = s[:, None] + pos[None, :]
    on = (x >= 0) & (x <= b.span)
    brute = np.max(np.sum(np.where(on, closed_influence(b, np.clip(x, 0, b.span)), 0) * F,
                          axis=1))
    assert smax == pytest.approx(brute, rel=1e-8)
    # not the symmetric position (docs/model.md §5.5): centre of the group at mid-span is 10 % lower
    sym = np.sum(F * closed_influence(b, np.clip(b.span / 2 + 4.664 + pos, 0, b.span))
                 * ((b.span / 2 + 4.664 + pos) >= 0) * ((b.span / 2 + 4.664 + pos) <= 10))
    assert smax > 1.05 * sym


# ------------------------------------------------------------------ moving force

ALPHAS = (0.1, 0.25, 0.5, 0.75, 1.0, 2.0)


@pytest.fixture(scope="module")
def fryba_if():
    return {a: fryba_impact_factor(a) for a in ALPHAS}


def fe_if(elements: int, alpha: float, dt: float) -> float:
    b = BridgeTrack(elements=elements)
    v = 2 * closed_f1(b) * b.span * alpha
    r = b.moving_force_response([0.0], [P], v, dt)
    return r.midspan_deflection.max() / b.static_midspan_max([0.0], [P])


def test_moving_force_converges_to_fryba(fryba_if):
    # Newmark average acceleration: period error (ω1 dt)²/12 ≈ 2e-6 at dt = 5e-5 s; the
    # maximum is sampled every dt. Measured |FE − Frýba|/Frýba: ≈ 1e-3 at 4 elements,
    # <= 1e-4 at 24 and 48. Tolerance 1e-3 (a tenth of docs/model.md §9's 1 %) at the fine
    # mesh; and the coarse mesh is worse than the fine one for every α of the brief.
    for a in ALPHAS:
        ref = fryba_if[a]
        fine = fe_if(48, a, 5e-5)
        assert fine == pytest.approx(ref, rel=1e-3), a
        if a <= 1.0:
            coarse = fe_if(4, a, 5e-5)
            assert abs(coarse - ref) > abs(fine - ref), a


def test_moving_force_24_elements_close_to_fryba(fryba_if):
    # the thesis's mesh: within 2e-4 of the 200-mode series (measured <= 4e-5 at
    # dt = 1e-4 s); α = 1 and 2 have the maximum at / after departure. Thesis §7.2.1 says
    # the FE values lie between Warburton and Frýba; measured, FE-24 coincides with Frýba
    # (on either side of it, by <= 4e-5) and is far closer to it than Warburton is.
    for a in ALPHAS:
        fe = fe_if(24, a, 1e-4)
        assert fe == pytest.approx(fryba_if[a], rel=2e-4), a
        gap = abs(fryba_impact_factor(a, terms=1) - fryba_if[a])
        if a != 1.0:  # at α = 1 both series give mode 1's departure value
            assert abs(fe - fryba_if[a]) < 0.1 * gap, a


def test_moving_force_history_matches_series_incl_free_vibration():
    b = BridgeTrack()
    for alpha in (0.5, 2.0):
        v = 2 * closed_f1(b) * b.span * alpha
        r = b.moving_force_response([0.0], [P], v, 5e-5)
        w = fryba_series_deflection(b.span / 2, r.time, load=P, speed=v, span=b.span, EI=b.EI,
                                    mu=b.mu)
        st = P * b.span**3 / (48 * b.EI)
        assert r.time[-1] > b.span / v + 1.5 / closed_f1(b)  # free vibration included
        assert np.max(np.abs(r.midspan_deflection - w)) < 1e-3 * st


def test_moving_axle_group_superposes_fryba():
    # thesis §7.2.1: four constant forces of a class 181 (159.3 kN, docs/model.md §4 geometry) at
    # 60 m/s; the FE history equals the superposed Frýba solutions (each axle entering at
    # its own time, free vibration after it leaves), and axles off the span load nothing.
    b = BridgeTrack()
    pos = np.array([0.0, -2.47, -6.858, -9.328])
    F = np.full(4, 159.3e3)
    v = 60.0
    r = b.moving_force_response(pos, F, v, 5e-5)
    assert r.midspan_deflection[0] == 0.0 and r.midspan_moment[0] == 0.0
    w = sum(fryba_series_deflection(b.span / 2, r.time + p / v, load=f, speed=v, span=b.span,
                                    EI=b.EI, mu=b.mu) for p, f in zip(pos, F, strict=True))
    smax = b.static_midspan_max(pos, F)
    assert np.max(np.abs(r.midspan_deflection - w)) < 1e-3 * smax
    impact = r.midspan_deflection.max() / smax
    assert impact == pytest.approx(w.max() / smax, rel=1e-3)
