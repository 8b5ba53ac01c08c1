"""Timoshenko FE rail on discrete pads, sleepers and ballast (thesis Ch. 6, docs/model.md §5.4).

The static checks compare against an independent model written here from scratch: a
Timoshenko beam of many two-node linear elements with one-point (reduced) shear integration,
the supports as series pad+ballast springs (statically the sleeper mass plays no part), solved
by scipy.sparse. It shares no code, shape function or DOF layout with the model under test.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from taichi_rail.errors import ModelError
from taichi_rail.tracks.fe_discrete import (
    THESIS_MESH,
    FEDiscreteTrack,
    timoshenko_mass,
    timoshenko_shape_functions,
    timoshenko_stiffness,
)

LOAD = 100e3
TRACK = FEDiscreteTrack(**THESIS_MESH)  # the numbers below are the thesis mesh's
MID = 35  # a central sleeper: x = 21.3 m


def _independent_static(track, x_load, load, sub=60, ballast_scale=None):
    """Reduced-integration linear Timoshenko beam, ``sub`` elements per bay.

    Returns (node x, w, support force per sleeper).
    """
    nb = track.n_sleepers
    n_el = nb * sub
    h = track.length / n_el
    x = h * np.arange(n_el + 1)
    EI, kGA = track.E * track.I, track.shear_coefficient * track.G * track.area
    kb = EI / h * np.array([[0, 0, 0, 0], [0, 1, 0, -1], [0, 0, 0, 0], [0, -1, 0, 1.0]])
    B = np.array([-1.0 / h, -0.5, 1.0 / h, -0.5])  # shear strain w' - psi at the midpoint
    ke = kb + kGA * h * np.outer(B, B)
    rows, cols, vals = [], [], []
    for e in range(n_el):
        d = np.array([2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3])
        rows.append(np.repeat(d, 4))
        cols.append(np.tile(d, 4))
        vals.append(ke.ravel())
    scale = np.ones(nb) if ballast_scale is None else np.asarray(ballast_scale, float)
    kb_s = track.k_ballast * scale
    k_series = track.k_pad * kb_s / (track.k_pad + kb_s)
    sleeper_node = sub // 2 + sub * np.arange(nb)
    rows.append(2 * sleeper_node)
    cols.append(2 * sleeper_node)
    vals.append(k_series)
    n = 2 * (n_el + 1)
    K = scipy.sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                        np.concatenate(cols))), shape=(n, n))
    f = np.zeros(n)
    i_load = int(round(x_load / h))
    assert abs(x[i_load] - x_load) < 1e-9
    f[2 * i_load] = load
    u = scipy.sparse.linalg.spsolve(K, f)
    w = u[0::2]
    return x, w, k_series * w[sleeper_node]


def _statics_moment(x0, reaction_x, reactions, load_x, load):
    """Sagging moment at x0 from the free body left of x0 (free left end)."""
    left = reaction_x < x0
    m = np.sum(reactions[left] * (x0 - reaction_x[left]))
    return m - (load * (x0 - load_x) if load_x < x0 else 0.0)


# ---------------------------------------------------------------------------- element
def test_stiffness_is_the_energy_of_the_shape_functions():
    # eq 6.2 re-derived: K = ∫ EI θ'ᵀθ' + κGA (w' − θ)ᵀ(w' − θ) dx with the element's own
    # shape functions (exact Gauss quadrature); also the shear strain is constant (IIE).
    L = 0.3
    phi = TRACK.phi(L)
    g, wg = np.polynomial.legendre.leggauss(5)
    g, wg = 0.5 * (g + 1), 0.5 * wg * L
    Nw, dNw, Nt, dNt = timoshenko_shape_functions(g, L, phi)
    gam = dNw - Nt
    Kq = (TRACK.EI * np.einsum("g,gi,gj->ij", wg, dNt, dNt)
          + TRACK.shear_stiffness * np.einsum("g,gi,gj->ij", wg, gam, gam))
    K = timoshenko_stiffness(TRACK.EI, L, phi)
    np.testing.assert_allclose(Kq, K, rtol=0, atol=1e-12 * np.abs(K).max())
    np.testing.assert_allclose(gam, np.broadcast_to(gam[0], gam.shape), atol=1e-12)
    assert phi == pytest.approx(3.2847, rel=1e-4)  # 12 EI / (κ G A l²) for 0.3 m


def test_euler_bernoulli_limit_and_thesis_mass_erratum():
    L, mu, rI = 0.3, 56.0, 7810.0 * 2.35e-5
    EI = 2.07e11 * 2.35e-5
    # Hermite (Euler-Bernoulli) element, written out.
    k_eb = EI / L**3 * np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                                 [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L**2, -6 * L, 4 * L**2]])
    m_eb = mu * L / 420 * np.array([[156, 22 * L, 54, -13 * L],
                                    [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                                    [54, 13 * L, 156, -22 * L],
                                    [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])

    def rot(c13):  # eq 6.4 rotary-inertia matrix, entry (1,3) as given
        return rI / (30 * L) * np.array([[36, 3 * L, c13, 3 * L], [3 * L, 4 * L**2, -3 * L, -L**2],
                                         [c13, -3 * L, 36, -3 * L],
                                         [3 * L, -L**2, -3 * L, 4 * L**2]])

    np.testing.assert_array_equal(timoshenko_stiffness(EI, L, 0.0), k_eb)
    np.testing.assert_allclose(timoshenko_mass(mu, rI, L, 0.0), m_eb + rot(-36), rtol=1e-13,
                               atol=1e-16)
    # The thesis prints -12: that matrix gives a rigid translation rotary inertia.
    r = np.array([1.0, 0.0, 1.0, 0.0])
    assert np.abs(rot(-12) @ r).max() > 0.1 * rI / L
    np.testing.assert_allclose(rot(-36) @ r, 0.0, atol=1e-12)
    # mass_model "eq-6.4": the thesis's (corrected) Hermite mass with the Timoshenko stiffness
    k_th, m_th = FEDiscreteTrack(mass_model="eq-6.4").rail_element_matrices(L)
    np.testing.assert_allclose(m_th, m_eb + rot(-36), rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(k_th, TRACK.rail_element_matrices(L)[0])
    assert not np.allclose(TRACK.rail_element_matrices(L)[1], m_th, rtol=1e-3)
    # G -> huge: the Timoshenko track element tends to Euler-Bernoulli (Φ ∝ 1/G).
    k_big, m_big = FEDiscreteTrack(G=81e9 * 1e8).rail_element_matrices(L)
    np.testing.assert_allclose(k_big, k_eb, rtol=1e-6, atol=1e-6 * np.abs(k_eb).max())
    np.testing.assert_allclose(m_big, m_eb + rot(-36), rtol=1e-6, atol=1e-9)


def test_local_flexibility_euler_limit():
    # G -> huge: the clamped-clamped Euler beam, P a³ b³ / (3 EI l³) under the load.
    t = FEDiscreteTrack(**THESIS_MESH, G=81e9 * 1e8)
    x0 = t.assemble().node_x[40]
    lel = 0.3
    for a in (0.05, 0.1, 0.15, 0.27):
        b = lel - a
        g = t.local_flexibility(x0 + a)
        assert g == pytest.approx(a**3 * b**3 / (3 * t.EI * lel**3), rel=1e-6)
    assert TRACK.local_flexibility(x0) == 0.0
    g_mid = TRACK.local_flexibility(x0 + 0.15)
    assert g_mid == pytest.approx(0.3 / (4 * TRACK.shear_stiffness) + 0.3**3 / (192 * TRACK.EI),
                                  rel=1e-9)


def test_mass_matrix_rigid_body_and_przemieniecki_coefficients():
    L = 0.3
    k, m = TRACK.rail_element_matrices(L)
    p, mu, rI = TRACK.phi(L), TRACK.mu, TRACK.rho * TRACK.I
    r = np.array([1.0, 0.0, 1.0, 0.0])
    assert r @ m @ r == pytest.approx(mu * L, rel=1e-13)  # translational mass μ l (μ ≈ ρA)
    assert TRACK.rho * TRACK.area == pytest.approx(TRACK.mu, rel=1e-4)
    np.testing.assert_allclose(k @ r, 0.0, atol=1e-6)
    rot = np.array([-L / 2, 1.0, L / 2, 1.0])  # rigid rotation about the mid-point
    np.testing.assert_allclose(k @ rot, 0.0, atol=1e-4)
    # kinetic energy of the rotation: μ L³/12 + ρI L (exact for a rigid rotation)
    assert rot @ m @ rot == pytest.approx(mu * L**3 / 12 + rI * L, rel=1e-12)
    # Closed forms (Przemieniecki 1968 / Friedman & Kosmatka 1993), Φ-dependent:
    a = (1 + p) ** 2
    m11 = mu * L * (13 / 35 + 7 * p / 10 + p * p / 3) / a + rI / L * (6 / 5) / a
    m22 = (mu * L**3 * (1 / 105 + p / 60 + p * p / 120)
           + rI * L * (2 / 15 + p / 6 + p * p / 3)) / a
    assert m[0, 0] == pytest.approx(m11, rel=1e-12)
    assert m[1, 1] == pytest.approx(m22, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(m) > 0)
    np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------- assembly
def test_assembly_maps_bandwidth_and_banded_storage():
    asm = TRACK.assemble()
    assert TRACK.n_sleepers == 70
    assert asm.node_x.size == 141 and asm.n_dof == 2 * 141 + 70
    np.testing.assert_allclose(asm.sleeper_x[[0, -1]], [0.3, 41.7])
    np.testing.assert_allclose(asm.node_x[asm.sleeper_nodes], asm.sleeper_x, atol=1e-12)
    np.testing.assert_allclose(np.diff(asm.node_x), 0.3)
    assert TRACK.uniform_mesh and TRACK.element_length == pytest.approx(0.3)
    np.testing.assert_allclose(asm.node_x, 0.3 * np.arange(141), atol=1e-12)
    assert len(set(asm.dof_labels)) == asm.n_dof
    assert asm.half_bandwidth == 4
    for A in (asm.M, asm.C, asm.K):
        np.testing.assert_allclose(A, A.T, rtol=0, atol=1e-9 * np.abs(A).max())
    r = asm.rigid_translation
    assert r @ asm.M @ r == pytest.approx(TRACK.mu * 42.0 + 250.0 * 70, rel=1e-12)
    b = np.random.default_rng(1).normal(size=asm.n_dof)
    p = asm.half_bandwidth
    x_band = scipy.linalg.solve_banded((p, p), asm.banded("K"), b)
    np.testing.assert_allclose(x_band, np.linalg.solve(asm.K, b), rtol=1e-8)
    with pytest.raises(ModelError, match="which"):
        asm.banded("X")


def test_odd_elements_per_bay_keeps_sleepers_on_nodes():
    for epb in (1, 3):
        t = FEDiscreteTrack(elements_per_bay=epb, length=6.0, record_margin=1.0)
        asm = t.assemble()
        np.testing.assert_allclose(asm.node_x[asm.sleeper_nodes], asm.sleeper_x, atol=1e-12)
        assert asm.node_x[0] == 0.0 and asm.node_x[-1] == 6.0
        assert np.all(np.diff(asm.node_x) > 0)
        assert not t.uniform_mesh
        # statics on a non-uniform mesh: still the exact nodal solution
        r = t.static_response([asm.sleeper_x[5]], [LOAD])
        ref = FEDiscreteTrack(length=6.0, record_margin=1.0).static_response(
            [asm.sleeper_x[5]], [LOAD])
        np.testing.assert_allclose(r.pad_forces, ref.pad_forces, rtol=1e-9, atol=1e-6)


def test_contact_weights_interpolation():
    asm = TRACK.assemble()
    x = np.linspace(15.0, 17.0, 37)
    dofs, w = TRACK.contact_weights(x)
    assert dofs.shape == (37, 4) and w.shape == (37, 4)
    # rigid translation and rigid rotation are reproduced exactly
    u = asm.rigid_translation
    np.testing.assert_allclose(np.sum(w * u[dofs], axis=1), 1.0, atol=1e-13)
    u = np.zeros(asm.n_dof)
    u[asm.w_dofs] = 2e-3 * (asm.node_x - 10.0)
    u[asm.theta_dofs] = 2e-3
    np.testing.assert_allclose(np.sum(w * u[dofs], axis=1), 2e-3 * (x - 10.0), atol=1e-15)
    mdofs, mw = TRACK.moment_weights(x)
    np.testing.assert_allclose(np.sum(mw * u[mdofs], axis=1), 0.0, atol=1e-6)
    # on a node: unit weight on that node's w
    d0, w0 = TRACK.contact_weights(asm.node_x[50])
    assert d0[0] == asm.w_dofs[50]
    np.testing.assert_allclose(w0, [1.0, 0.0, 0.0, 0.0], atol=1e-14)
    # the consistent load does the work P w(x) on any displacement field
    u = np.random.default_rng(2).normal(size=asm.n_dof)
    f = TRACK.load_vector([16.13], [LOAD])
    d, ww = TRACK.contact_weights(16.13)
    assert f @ u == pytest.approx(LOAD * ww @ u[d], rel=1e-12)
    S = TRACK.contact_matrix([16.13, 20.0])
    assert S.shape == (asm.n_dof, 2)
    np.testing.assert_allclose(S[:, 0], f / LOAD, rtol=1e-14)
    with pytest.raises(ModelError, match="x"):
        TRACK.contact_weights(42.5)


# ---------------------------------------------------------------------------- statics
@pytest.mark.parametrize("where", ["sleeper", "mid-bay"])
def test_static_against_independent_timoshenko_model(where):
    x_load = TRACK.assemble().sleeper_x[MID] + (0.0 if where == "sleeper" else 0.3)
    res = TRACK.static_response([x_load], [LOAD])
    x_ref, w_ref, R_ref = _independent_static(TRACK, x_load, LOAD)
    w0_ref = w_ref[np.argmin(np.abs(x_ref - x_load))]
    # The reference converges as O(h²); with 60 elements per bay (h = 1 cm) against 30 it
    # moves by < 0.02 %, so 0.1 % bounds its error with margin; the FE is exact at nodes.
    assert res.deflection_at_loads[0] == pytest.approx(w0_ref, rel=1e-3)
    near = slice(MID - 3, MID + 5)
    scale = np.max(R_ref)
    np.testing.assert_allclose(res.pad_forces[near], R_ref[near], rtol=0, atol=1e-3 * scale)
    np.testing.assert_allclose(res.ballast_forces[near], R_ref[near], rtol=0, atol=1e-3 * scale)
    # moment under the load from statics of the reference reactions
    M_ref = _statics_moment(x_load, res.assembly.sleeper_x, R_ref, x_load, LOAD)
    assert res.moment_at_loads[0] == pytest.approx(M_ref, rel=1e-3)
    # and from statics of the model's own pad forces (internal consistency, round-off)
    M_own = _statics_moment(x_load, res.assembly.sleeper_x, res.pad_forces, x_load, LOAD)
    assert res.moment_at_loads[0] == pytest.approx(M_own, rel=1e-9)


def test_independent_model_converged():
    x_load = TRACK.assemble().sleeper_x[MID]
    _, w30, R30 = _independent_static(TRACK, x_load, LOAD, sub=30)
    _, w60, R60 = _independent_static(TRACK, x_load, LOAD, sub=60)
    assert np.max(np.abs(w30 - w60[::2])) < 2e-4 * np.max(w60)
    assert np.max(np.abs(R30 - R60)) < 2e-4 * np.max(R60)


def test_static_winkler_sanity():
    # Continuous Euler-Bernoulli Winkler beam with k_eq = (pad ⊕ ballast)/bay (Hetényi):
    # the discrete, shear-flexible rail deflects 5-10 % more; the mean of the over-sleeper
    # and mid-bay deflections lies within 10 % of w0 = Pλ/2k.
    k_s = TRACK.k_pad * TRACK.k_ballast / (TRACK.k_pad + TRACK.k_ballast)
    k_eq = k_s / TRACK.bay
    lam = (k_eq / (4 * TRACK.EI)) ** 0.25
    w0 = LOAD * lam / (2 * k_eq)
    xs = TRACK.assemble().sleeper_x[MID]
    w = [TRACK.static_response([x], [LOAD]).deflection_at_loads[0] for x in (xs, xs + 0.3)]
    assert w[0] < w[1]
    assert np.mean(w) == pytest.approx(w0, rel=0.10)
    assert np.mean(w) > w0


@pytest.mark.parametrize("self_weight", [False, True])
def test_equilibrium(self_weight):
    xs = TRACK.assemble().sleeper_x[MID]
    res = TRACK.static_response([xs + 0.1, xs + 3.1], [LOAD, 0.5 * LOAD],
                                self_weight=self_weight)
    total = 1.5 * LOAD + (9.81 * (TRACK.mu * TRACK.length + TRACK.m_sleeper * 70)
                          if self_weight else 0.0)
    assert res.ballast_forces.sum() == pytest.approx(total, rel=1e-10)
    gravity_pad = 9.81 * TRACK.mu * TRACK.length if self_weight else 0.0
    assert res.pad_forces.sum() == pytest.approx(1.5 * LOAD + gravity_pad, rel=1e-10)


def test_rigid_supports_limit():
    xs = TRACK.assemble().sleeper_x[MID]
    w = []
    for f in (1.0, 1e2, 1e4, 1e6):
        t = FEDiscreteTrack(k_pad=2.8e8 * f, k_ballast=4.66e7 * f)
        w.append(t.static_response([xs], [LOAD]).deflection_at_loads[0])
    w = np.array(w)
    assert w[-1] < 1e-5 * w[0]  # rigid supports: w ≈ P / (k_pad ⊕ k_ballast) / (load share)
    # the deflection over a sleeper falls like 1/k once the supports dominate
    assert w[2] / w[3] == pytest.approx(100.0, rel=0.05)


def test_mesh_refinement():
    # Nodal loads: the interdependent-interpolation element is exact for statics, so every
    # mesh gives the same nodal solution to round-off.
    xs = TRACK.assemble().sleeper_x[MID]
    plain = {"interior_flexibility": False}  # the shape functions alone
    ref = {}
    for epb in (2, 4, 8):
        t = FEDiscreteTrack(elements_per_bay=epb, **plain)
        for dx in (0.0, 0.3):
            r = t.static_response([xs + dx], [LOAD])
            if dx in ref:
                np.testing.assert_allclose(r.pad_forces, ref[dx].pad_forces, rtol=1e-9,
                                           atol=1e-7 * LOAD)
                assert r.deflection_at_loads[0] == pytest.approx(
                    ref[dx].deflection_at_loads[0], rel=1e-9)
            else:
                ref[dx] = r
    # A load between nodes (0.1 m past a sleeper): the shape functions miss the load's
    # particular solution inside the element; the error falls with the element size and
    # vanishes where the point is a node (12 elements per bay).
    exact = FEDiscreteTrack(elements_per_bay=12).static_response([xs + 0.1], [LOAD])
    err = []
    for epb in (2, 4, 8):
        r = FEDiscreteTrack(elements_per_bay=epb, **plain).static_response([xs + 0.1], [LOAD])
        err.append(abs(r.deflection_at_loads[0] / exact.deflection_at_loads[0] - 1))
    # The missing part is mostly the shear kink of the fixed-fixed element,
    # P ξ(1−ξ) l / κGA (O(l): it halves with the element; the bending part is O(l³)):
    # 3.3 % of the deflection at 2 elements per bay, 0.8 % at 8.
    for epb, e in zip((2, 4, 8), err, strict=True):
        lel = TRACK.bay / epb
        xi = (0.1 % lel) / lel
        kink = LOAD * xi * (1 - xi) * lel / TRACK.shear_stiffness
        assert e * exact.deflection_at_loads[0] == pytest.approx(kink, rel=0.1)
    assert err[0] > err[1] > err[2]
    assert err[0] / err[2] == pytest.approx(4.0, rel=0.15)
    # local_flexibility restores the exact static deflection at any point, any mesh; with
    # interior_flexibility (the default) static_response adds it itself
    for epb in (2, 4, 8):
        t = FEDiscreteTrack(elements_per_bay=epb, **plain)
        r = t.static_response([xs + 0.1], [LOAD])
        w_exact = r.deflection_at_loads[0] + t.local_flexibility(xs + 0.1) * LOAD
        assert w_exact == pytest.approx(exact.deflection_at_loads[0], rel=1e-9)
        with_g = FEDiscreteTrack(elements_per_bay=epb).static_response([xs + 0.1], [LOAD])
        assert with_g.deflection_at_loads[0] == pytest.approx(w_exact, rel=1e-12)
    # Dynamics: mid-bay point receptance. Away from the pinned-pinned resonance (100, 500,
    # 1500 Hz) 8 elements per bay are within 1 % of 16; the resonance itself (≈ 977 Hz)
    # converges from above (consistent mass): 2 elements per bay put it ≈ 4 % high.
    H, f_pp = {}, {}
    for epb in (2, 4, 8, 16):
        H[epb], f_pp[epb] = _midbay_receptance(FEDiscreteTrack(elements_per_bay=epb), xs + 0.3)
    e = {epb: np.abs(H[epb] / H[16] - 1) for epb in (2, 4, 8)}
    assert np.all(e[8] < 0.01)
    assert np.all(e[8] <= e[4] + 1e-12) and np.all(e[4] <= e[2] + 1e-12)
    assert f_pp[2] > f_pp[4] > f_pp[8] >= f_pp[16]
    assert f_pp[2] == pytest.approx(f_pp[16], rel=0.05)
    assert f_pp[8] == pytest.approx(f_pp[16], rel=0.005)
    assert 900.0 < f_pp[16] < 1100.0  # pinned-pinned frequency of a 0.6 m bay, ≈ 1 kHz


def _midbay_receptance(t, x):
    """|receptance| at 100, 500, 1500 Hz [m/N] and the frequency of its maximum in
    900-1100 Hz (2 Hz grid) [Hz] at point x."""
    asm = t.assemble()
    d, w = t.contact_weights(x)
    s = np.zeros(asm.n_dof, dtype=complex)
    s[d] = w
    p = asm.half_bandwidth
    K, M, C = asm.banded("K"), asm.banded("M"), asm.banded("C")

    def h(f):
        om = 2 * np.pi * f
        return abs(s @ scipy.linalg.solve_banded((p, p), K - om**2 * M + 1j * om * C, s))

    grid = np.arange(900.0, 1100.0 + 1, 2.0)
    peak = grid[np.argmax([h(f) for f in grid])]
    return np.array([h(f) for f in (100.0, 500.0, 1500.0)]), peak


def test_hung_sleeper():
    xs = TRACK.assemble().sleeper_x[MID]
    base = TRACK.static_response([xs], [LOAD])
    scale = np.ones(70)
    scale[MID] = 0.0
    hung = TRACK.static_response([xs], [LOAD], ballast_scale=scale)
    assert hung.deflection_at_loads[0] > 1.5 * base.deflection_at_loads[0]
    assert hung.ballast_forces[MID] == 0.0
    assert hung.pad_forces[MID] == pytest.approx(0.0, abs=1e-6 * LOAD)  # hangs on its pad
    for s in (MID - 1, MID + 1):
        assert hung.pad_forces[s] > base.pad_forces[s]
    assert hung.ballast_forces.sum() == pytest.approx(LOAD, rel=1e-10)
    # against the independent model with the same missing support
    x_ref, w_ref, R_ref = _independent_static(TRACK, xs, LOAD, ballast_scale=scale)
    assert hung.deflection_at_loads[0] == pytest.approx(w_ref[np.argmin(np.abs(x_ref - xs))],
                                                        rel=1e-3)
    np.testing.assert_allclose(hung.ballast_forces, R_ref, atol=1e-3 * R_ref.max())
    with pytest.raises(ModelError, match="track.ballast_scale"):
        TRACK.static_response([xs], [LOAD], ballast_scale=np.zeros(70))
    with pytest.raises(ModelError, match="track.ballast_scale"):
        TRACK.assemble(np.ones(69))


def test_lift_off():
    assert FEDiscreteTrack(lift_off=True).lift_off is True
    xs = TRACK.assemble().sleeper_x[MID]
    lin = TRACK.static_response([xs], [LOAD])
    assert lin.pad_forces.min() < 0  # the linear track pulls down some sleepers
    t = FEDiscreteTrack(**THESIS_MESH, lift_off=True)
    res = t.static_response([xs], [LOAD])
    assert res.pad_forces.min() >= 0.0 and res.ballast_forces.min() >= 0.0
    assert res.ballast_forces.sum() == pytest.approx(LOAD, rel=1e-9)
    assert res.deflection_at_loads[0] > lin.deflection_at_loads[0]
    # clipping rule for the kernel: no force in tension or across an open gap
    asm = t.assemble()
    u = np.zeros((3, asm.n_dof))
    v = np.zeros((3, asm.n_dof))
    r, s = asm.w_dofs[asm.sleeper_nodes[0]], asm.sleeper_dofs[0]
    u[0, r], u[0, s] = 1e-4, 0.5e-4            # both compressed
    u[1, r], u[1, s], v[1, s] = -1e-4, -1e-4, 10.0   # ballast gap open, closing fast
    u[2, r], u[2, s], v[2, r] = 2e-4, 1e-4, -10.0    # pad compressed, opening fast
    pad, bal = t.support_forces(u, v)
    assert pad[0, 0] == pytest.approx(2.8e8 * 0.5e-4)
    assert bal[0, 0] == pytest.approx(4.66e7 * 0.5e-4)
    assert bal[1, 0] == 0.0 and pad[1, 0] == 0.0
    assert pad[2, 0] == 0.0 and bal[2, 0] > 0
    pad_lin, _ = TRACK.support_forces(u, v)
    assert pad_lin[2, 0] < 0


def test_validation():
    for kw, key in ((dict(length=42.1), "track.length"), (dict(length=0.6), "track.length"),
                    (dict(elements_per_bay=0), "track.elements_per_bay"),
                    (dict(elements_per_bay=2.0), "track.elements_per_bay"),
                    (dict(elements_per_bay=True), "track.elements_per_bay"),
                    (dict(k_pad=-1.0), "track.k_pad"), (dict(m_sleeper=0.0), "track.m_sleeper"),
                    (dict(c_ballast=float("nan")), "track.c_ballast"),
                    (dict(lift_off=1), "track.lift_off"),
                    (dict(record_margin=21.0), "track.record_margin"),
                    (dict(shear_coefficient=0.0), "track.shear_coefficient"),
                    (dict(mass_model="lumped"), "track.mass_model")):
        with pytest.raises(ModelError, match=key.replace(".", r"\.")):
            FEDiscreteTrack(**kw)
    with pytest.raises(ModelError, match="track.bogus"):
        FEDiscreteTrack.from_parameters(bogus=1.0)
    t = FEDiscreteTrack.from_parameters(k_ballast=2.33e7, c_pad=0.0)
    assert t.k_ballast == 2.33e7 and t.model == "fe-discrete"
    assert set(FEDiscreteTrack.PARAMETERS) == set(t.parameters())
    assert not t.has_matrices  # fixed mesh: no co-moving matrices
    assert t.recording_window == (15.0, 27.0)

