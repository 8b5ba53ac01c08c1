"""The ``fe-discrete`` mesh against the exact receptance of the infinite periodically
supported Timoshenko rail (tests/exact/periodic_timoshenko.py, which shares no code with
the project).

FE point receptance as :mod:`analysis.bay_average` computes it,
``R = Sᵀ (K − ω² M + iω C)⁻¹ S`` on a fixed 60-bay mesh, ``S`` the consistent contact
vector, at ``s`` past the middle sleeper; optionally plus the static interior flexibility
``g`` of the loaded element (scripts/fe_discrete_mesh_convergence.py, where the table is
printed). The mesh is an explicit argument of every test: the measured errors of each
``elements_per_bay`` are recorded below as upper bounds (they document the gap of the
thesis mesh, 2 elements per bay), and the meshes that meet the acceptance the project
needs (``|R/α − 1| ≤ 3 %`` over 20–800 Hz at ``s = 0, bay/4, bay/2``, pinned-pinned within
1 %) are checked against it.
"""

from __future__ import annotations

import numpy as np
import pytest

from scripts import fe_discrete_mesh_convergence as conv
from taichi_rail.tracks import THESIS_MESH, FEDiscreteTrack
from tests.exact.periodic_timoshenko import PeriodicTrack, point_receptance

MEASURED = {
    # (elements_per_bay, g added): max |R/α − 1| over 20–800 Hz [%] at s = 0, bay/8, bay/4,
    # bay/2 and at the worst s of the bay (s = j bay / 48), then the errors [%] of the
    # pinned-pinned peak (60-bay mesh), the one-bay pinned-pinned eigenvalue and the
    # rail-on-pad peak. Mass model "timoshenko" (the default).
    (2, False): (7.842, 29.494, 36.162, 4.872, 36.424, 3.80, 3.99, 0.80),
    (2, True): (7.842, 7.563, 11.999, 4.872, 11.999, 3.80, 3.99, 0.80),
    (4, False): (1.932, 18.952, 1.275, 1.149, 18.952, 0.80, 0.98, 0.19),
    (4, True): (1.932, 2.695, 1.275, 1.149, 3.218, 0.80, 0.98, 0.19),
    (6, False): (0.896, 9.346, 11.263, 0.505, 12.979, 0.26, 0.43, 0.08),
    (6, True): (0.896, 0.721, 1.280, 0.505, 1.478, 0.26, 0.43, 0.08),
    (8, False): (0.534, 0.487, 0.342, 0.283, 9.878, 0.07, 0.24, 0.05),
    (8, True): (0.534, 0.487, 0.342, 0.283, 0.853, 0.07, 0.24, 0.05),
}
"""Measured on the default track. Uncorrected points inside an element are worst near
170–190 Hz, where ``|α|`` has its minimum (1e-9 m/N against 1.1e-8 static) and the missed
in-element flexibility (``g`` up to 4e-10 m/N for 0.3 m elements) is largest relative to
it; elsewhere (nodes, or with ``g``) the worst is at 800 Hz, from the mass, which converges
as ``h²`` (the pinned-pinned errors fall 4.0× per halving of the element)."""

ACCEPTED = [(4, False), (4, True), (6, True), (8, False), (8, True)]
"""Meshes that meet the acceptance. At 4 and 8 elements per bay ``s = 0, bay/4, bay/2`` are
all nodes, where ``g = 0``: between nodes the uncorrected error is up to 19 % (4) and 9.9 %
(8); with ``g``, 6 elements per bay are the fewest within 3 % at every ``s`` (1.5 %), 4
reach 3.2 %."""


@pytest.fixture(scope="module")
def results() -> dict[tuple[int, bool], conv.MeshResult]:
    """The convergence study of the script (400 frequencies, 60 bays), by mesh."""
    return {(r.elements_per_bay, r.corrected): r for r in conv.convergence((2, 4, 6, 8))}


def test_default_mesh_is_accepted() -> None:
    """The shipped default mesh (4 elements per bay with the interior flexibility) is one
    of the meshes that meet the acceptance; the thesis mesh is not."""
    default = FEDiscreteTrack()
    assert (default.elements_per_bay, default.interior_flexibility) in ACCEPTED
    assert (THESIS_MESH["elements_per_bay"], THESIS_MESH["interior_flexibility"]) not in ACCEPTED


def test_oracle_has_the_track_defaults() -> None:
    """The oracle's defaults are the project's track defaults (CEN 56 E 1, Table 6.1)."""
    assert conv.oracle_track(FEDiscreteTrack()) == PeriodicTrack()


@pytest.mark.parametrize("elements_per_bay", [2, 4, 6])
def test_static_receptance_is_exact(elements_per_bay: int) -> None:
    """At ``ω = 0`` the FE receptance is exact on nodes and, with ``g``, anywhere (the
    interdependent-interpolation element is exact for static nodal loads): 1e-9 relative,
    i.e. the oracle, the FE and ``g`` agree to round-off."""
    s = np.array([0.0, 0.02, 0.05, 0.075, 0.1, 0.15, 0.21, 0.3, 0.44])
    rec = conv.FEPointReceptance(elements_per_bay, tuple(s))
    exact = np.array([point_receptance(PeriodicTrack(), np.zeros(1), v)[0] for v in s])
    np.testing.assert_allclose(rec(np.zeros(1), corrected=True)[0], exact, rtol=1e-9)
    h = 0.6 / elements_per_bay
    on_node = np.abs(s / h - np.round(s / h)) < 1e-9
    np.testing.assert_allclose(rec(np.zeros(1))[0][on_node], exact[on_node], rtol=1e-9)
    assert np.all(rec.flexibility[~on_node] > 1e-3 * exact[~on_node])


def test_clamped_flexibility() -> None:
    """``g`` of the script equals the project's :meth:`FEDiscreteTrack.local_flexibility`
    (1e-9) and the Euler-Bernoulli ``a³b³/(3 EI l³)`` for a stiff shear (1e-6); the
    bending-plus-shear sum ``a³b³/(3 EI l³) + ab/(κGA l)`` is exact only mid-element (and
    on nodes): 1.05 % low at a quarter of a 0.3 m element, at most 1.4 % low (a ≈ l/7)."""
    tr = FEDiscreteTrack()
    EI, kGA = tr.EI, tr.shear_stiffness
    x0 = tr.bay * 30.5
    for epb in (2, 4, 6):
        t = FEDiscreteTrack(elements_per_bay=epb)
        h = t.bay / epb
        a = h * np.array([0.1, 0.25, 0.5, 0.6, 0.9])
        np.testing.assert_allclose(conv.clamped_flexibility(a, h, EI, kGA),
                                   t.local_flexibility(x0 + a), rtol=1e-9)
    h, a = 0.3, np.array([0.03, 0.075, 0.15, 0.2])
    b = h - a
    np.testing.assert_allclose(conv.clamped_flexibility(a, h, EI, 1e10 * kGA),
                               a**3 * b**3 / (3 * EI * h**3), rtol=1e-6)
    simple = a**3 * b**3 / (3 * EI * h**3) + a * b / (kGA * h)
    exact = conv.clamped_flexibility(a, h, EI, kGA)
    assert exact[2] == pytest.approx(simple[2], rel=1e-12)
    assert exact[1] / simple[1] - 1.0 == pytest.approx(0.0105, abs=2e-4)


@pytest.mark.parametrize(("elements_per_bay", "corrected"), list(MEASURED))
def test_mesh_errors_within_measured(results, elements_per_bay: int, corrected: bool
                                     ) -> None:
    """Every error of the mesh is at most its recorded value (+1 % of it)."""
    r = results[elements_per_bay, corrected]
    got = [100 * e.complex_error for e in (*r.at, r.whole_bay)] + [
        100 * r.pinned_pinned_error, 100 * r.pinned_pinned_eigenvalue_error,
        100 * r.rail_on_pad_error]
    for value, bound in zip(got, MEASURED[elements_per_bay, corrected], strict=True):
        assert abs(value) <= 1.01 * bound + 0.005, (got, MEASURED[elements_per_bay, corrected])


@pytest.mark.parametrize(("elements_per_bay", "corrected"), ACCEPTED)
def test_acceptance(results, elements_per_bay: int, corrected: bool) -> None:
    """``|R/α − 1| ≤ 3 %`` over 20–800 Hz at ``s = 0, bay/4, bay/2`` and both FE
    pinned-pinned frequencies within 1 % of the exact 977.68 Hz."""
    r = results[elements_per_bay, corrected]
    for q in (0.0, 0.25, 0.5):
        assert r.at[conv.TABLE_POSITIONS.index(q)].complex_error <= conv.ACCEPT_RECEPTANCE, q
    assert abs(r.pinned_pinned_error) <= conv.ACCEPT_PINNED_PINNED
    assert abs(r.pinned_pinned_eigenvalue_error) <= conv.ACCEPT_PINNED_PINNED
    assert r.accepted
