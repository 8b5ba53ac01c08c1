"""Mesh convergence of the ``fe-discrete`` track's point receptance against the exact
periodically supported Timoshenko rail (tests/exact/periodic_timoshenko.py).

For each ``elements_per_bay`` the FE point receptance ``R(ω, x) = S(x)ᵀ D(ω)⁻¹ S(x)``
(``D = K − ω² M + iω C`` of the fixed mesh, ``S`` the consistent contact vector, as
``analysis.bay_average`` computes it) at a distance ``s`` past the middle sleeper of a
60-bay rail is compared over 20–800 Hz (400 log-spaced frequencies) with the exact
receptance ``α(ω, s)`` of the infinite periodic rail, with and without the static
interior flexibility ``g`` (:func:`clamped_flexibility`):
``R_corr(ω, x) = R(ω, x) + g(x)``. Printed: the largest ``|R/α − 1|`` (the complex ratio)
and the largest ``||R|/|α| − 1|`` at ``s = 0, bay/8, bay/4, bay/2`` and over the whole
bay (``s = j bay / 48``), with the frequency where each occurs, and the pinned-pinned and
rail-on-pad resonances (peaks of ``|R|`` at mid-bay and over a sleeper, both on nodes of an
even mesh, so ``g`` does not move them) with their errors, and the FE's pinned-pinned
eigenfrequency of one bay (``w = 0`` at both sleepers: the infinite FE periodic structure's
value). The peak on the finite free-ended mesh lies below that eigenvalue by an amount that
falls as the square of the mesh length (waves near the pinned-pinned frequency hardly
decay, so the free ends are felt): 1.8 Hz on 60 bays, 0.46 Hz on 120, 0.12 Hz on 240 (2
elements per bay); the exact infinite rail's peak equals its eigenvalue to 1e-5 Hz.

Acceptance (as the project needs it): ``|R/α − 1| ≤ 3 %`` over 20–800 Hz at
``s = 0, bay/4, bay/2`` and the pinned-pinned frequency within 1 %.

Usage (from the checkout root)::

    PYTHONPATH=. python scripts/fe_discrete_mesh_convergence.py [--elements 2 4 6 8]
        [--mass-model timoshenko] [--bays 60] [--frequencies 400]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from taichi_rail.tracks import FEDiscreteTrack
from tests.exact.periodic_timoshenko import (
    PeriodicTrack,
    pinned_pinned_frequency,
    pinned_pinned_peak,
    point_receptance,
    rail_on_pad_resonance,
)

F_LO, F_HI = 20.0, 800.0
"""Frequency band of the comparison [Hz]."""

TABLE_POSITIONS = (0.0, 1.0 / 8.0, 1.0 / 4.0, 1.0 / 2.0)
"""Positions past a sleeper in the table, as fractions of the bay [-]."""

BAY_POSITIONS = tuple(j / 48.0 for j in range(25))
"""Positions for the worst case over the bay (``0 … bay/2``; ``α(s) = α(bay − s)``), as
fractions of the bay [-]: every node and element middle of 2, 4, 6 and 8 elements per
bay."""

ACCEPT_RECEPTANCE = 0.03
"""Largest ``|R/α − 1|`` accepted at ``s = 0, bay/4, bay/2`` [-]."""

ACCEPT_PINNED_PINNED = 0.01
"""Largest relative error of the pinned-pinned frequency accepted [-]."""


def clamped_flexibility(a: np.ndarray, length: float, EI: float, kGA: float) -> np.ndarray:
    """Static deflection [m/N] under a unit point force at ``a`` of a Timoshenko beam of
    length ``l`` clamped at both ends (``w = θ = 0``).

    With ``b = l − a`` and ``Φ = 12 EI / (κGA l²)``::

        g = a b [4 a² b² + Φ l² (l² + a b) + Φ² l⁴] / (12 EI l³ (1 + Φ))
          = a³ b³ / (3 EI l³) + a b / (κGA l) + Φ a² b² (a − b)² / (12 EI l³ (1 + Φ)).

    Derivation: with the end shear ``V_A`` and moment ``m_A`` as unknowns,
    ``V = V_A − P H(x − a)``, ``m = m_A − V_A x + P (x − a)₊`` (``m = EI θ'``) and
    ``w' = θ + V / κGA``; ``θ(l) = 0`` and ``w(l) = 0`` give
    ``V_A = P b (b (l + 2a) + Φ l²) / (l³ (1 + Φ))``,
    ``m_A = V_A l / 2 − P b² / (2 l)``, and
    ``w(a) = (m_A a² / 2 − V_A a³ / 6) / EI + V_A a / κGA``. The bending-plus-shear sum
    ``a³b³/(3 EI l³) + ab/(κGA l)`` is exact only at mid-element and at the nodes: shear
    flexibility moves the redundant end shear (off-centre loads only), which adds the last
    term (3e-12 m/N, 1 % of ``g``, at a quarter of a 0.3 m element).

    The project's cubic (interdependent interpolation) element reproduces the static
    solution exactly at its nodes for nodal loads, so for a point force inside an element
    the exact static deflection under it is the FE value (shape functions) plus ``g`` of
    that element (the element clamped at its nodes carrying the force).

    Parameters
    ----------
    a: distance of the force from the element's left node [m], in ``[0, l]``.
    length: element length ``l`` [m]. EI: bending stiffness [N m²]. kGA: shear stiffness
    κGA [N].
    """
    a = np.asarray(a, dtype=float)
    L = float(length)
    b = L - a
    phi = 12.0 * EI / (kGA * L**2)
    ab = a * b
    return ab * (4.0 * ab**2 + phi * L**2 * (L**2 + ab) + phi**2 * L**4) / (
        12.0 * EI * L**3 * (1.0 + phi))


def oracle_track(track: FEDiscreteTrack) -> PeriodicTrack:
    """The exact periodic rail with the rail and support properties of ``track``."""
    return PeriodicTrack(E=track.E, G=track.G, area=track.area, I=track.I,
                         shear_coefficient=track.shear_coefficient, rho=track.rho,
                         mu=track.mu, k_pad=track.k_pad, c_pad=track.c_pad,
                         m_sleeper=track.m_sleeper, k_ballast=track.k_ballast,
                         c_ballast=track.c_ballast, bay=track.bay)


@dataclass(frozen=True)
class FEPointReceptance:
    """Point receptances of a fixed ``fe-discrete`` mesh past its middle sleeper.

    Attributes
    ----------
    elements_per_bay: elements between sleepers [-]. n_bays: rail length in bays [-]
    (free ends half a bay past the end sleepers). mass_model: the rail element mass
    (``"timoshenko"`` or ``"eq-6.4"``). positions: distances ``s`` past the middle sleeper
    [m], ``(n_s,)``, each in ``[0, bay)``.
    """

    elements_per_bay: int
    positions: tuple[float, ...]
    n_bays: int = 60
    mass_model: str = "timoshenko"

    @cached_property
    def track(self) -> FEDiscreteTrack:
        """The mesh (moving window off: the project's default)."""
        bay = FEDiscreteTrack().bay
        # record_margin only limits time-domain recording; 0 admits short meshes
        return FEDiscreteTrack(length=self.n_bays * bay, elements_per_bay=self.elements_per_bay,
                               mass_model=self.mass_model, record_margin=0.0)

    @cached_property
    def x(self) -> np.ndarray:
        """Mesh coordinates of the points [m], ``(n_s,)``."""
        tr = self.track
        return tr.bay * (0.5 + self.n_bays // 2) + np.asarray(self.positions, dtype=float)

    @cached_property
    def _band(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        asm = self.track.assemble()
        S = self.track.contact_matrix(self.x).astype(complex)
        return asm.half_bandwidth, asm.banded("M"), asm.banded("C"), asm.banded("K"), S

    @cached_property
    def flexibility(self) -> np.ndarray:
        """Static interior flexibility ``g`` [m/N] at the points, ``(n_s,)``: 0 on nodes.

        The bay holds ``elements_per_bay`` equal elements of ``l = bay / elements_per_bay``
        starting at the sleeper, so the point lies ``a = s mod l`` past a node."""
        tr = self.track
        h = tr.bay / self.elements_per_bay
        s = np.asarray(self.positions, dtype=float)
        a = s - np.floor(s / h + 1e-9) * h
        a = np.where(np.abs(a) < 1e-9 * h, 0.0, a)
        return clamped_flexibility(a, h, tr.E * tr.I, tr.shear_coefficient * tr.G * tr.area)

    def __call__(self, frequency_hz: np.ndarray, corrected: bool = False) -> np.ndarray:
        """``R(f, x_j)`` [m/N], ``(n_f, n_s)``; with ``corrected`` plus :attr:`flexibility`."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        p, Mb, Cb, Kb, S = self._band
        out = np.empty((f.size, S.shape[1]), dtype=complex)
        for k, w in enumerate(2.0 * np.pi * f):
            X = sla.solve_banded((p, p), Kb - w**2 * Mb + 1j * w * Cb, S, check_finite=False)
            out[k] = np.einsum("nj,nj->j", S, X)
        return out + self.flexibility[None, :] if corrected else out


def fe_peak(rec: FEPointReceptance, column: int, f_lo: float, f_hi: float,
            n_grid: int = 241) -> float:
    """Frequency [Hz] of the largest ``|R|`` of ``rec`` at point ``column`` in
    ``[f_lo, f_hi]``: log grid of ``n_grid`` points, refined to 1e-6 Hz."""
    f = np.geomspace(f_lo, f_hi, n_grid)
    j = int(np.argmax(np.abs(rec(f)[:, column])))
    lo, hi = f[max(j - 1, 0)], f[min(j + 1, f.size - 1)]
    res = minimize_scalar(lambda v: -abs(rec(np.array([v]))[0, column]), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-6})
    return float(res.x)


def fe_pinned_pinned_eigenvalue(elements_per_bay: int, mass_model: str = "timoshenko"
                                ) -> float:
    """Lowest eigenfrequency [Hz] of one bay of the FE rail (``elements_per_bay`` elements
    from :meth:`FEDiscreteTrack.rail_element_matrices`) with ``w = 0`` at both sleepers
    and ``θ`` free: the FE's undamped pinned-pinned frequency."""
    tr = FEDiscreteTrack(elements_per_bay=elements_per_bay, mass_model=mass_model)
    k, m = tr.rail_element_matrices(tr.bay / elements_per_bay)
    n = 2 * (elements_per_bay + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements_per_bay):
        d = slice(2 * e, 2 * e + 4)
        K[d, d] += k
        M[d, d] += m
    keep = [i for i in range(n) if i not in (0, n - 2)]
    ev = sla.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True)
    return math.sqrt(ev[0]) / (2.0 * math.pi)


@dataclass(frozen=True)
class ErrorAt:
    """Largest error over the band at one position (or the worst position of a set).

    Attributes
    ----------
    complex_error: max ``|R/α − 1|`` [-]. complex_f: its frequency [Hz].
    magnitude_error: max ``||R|/|α| − 1|`` [-]. magnitude_f: its frequency [Hz].
    s: the position [m] where the complex error is largest.
    """

    complex_error: float
    complex_f: float
    magnitude_error: float
    magnitude_f: float
    s: float


def band_errors(R: np.ndarray, alpha: np.ndarray, f: np.ndarray,
                positions: np.ndarray) -> ErrorAt:
    """The :class:`ErrorAt` of ``R`` against ``alpha`` (both ``(n_f, n_s)``) over all
    frequencies ``f`` [Hz] and positions ``positions`` [m]."""
    ec = np.abs(R / alpha - 1.0)
    em = np.abs(np.abs(R) / np.abs(alpha) - 1.0)
    ic = np.unravel_index(np.argmax(ec), ec.shape)
    im = np.unravel_index(np.argmax(em), em.shape)
    return ErrorAt(float(ec[ic]), float(f[ic[0]]), float(em[im]), float(f[im[0]]),
                   float(positions[ic[1]]))


@dataclass(frozen=True)
class MeshResult:
    """Errors of one mesh against the exact receptance.

    Attributes
    ----------
    elements_per_bay, corrected, mass_model: the option.
    at: :class:`ErrorAt` per fraction of :data:`TABLE_POSITIONS`, in that order.
    whole_bay: worst :class:`ErrorAt` over :data:`BAY_POSITIONS`.
    pinned_pinned, rail_on_pad: FE resonance frequencies [Hz] (peaks of ``|R|``).
    pinned_pinned_eigenvalue: FE one-bay pinned-pinned eigenfrequency [Hz].
    pinned_pinned_exact, rail_on_pad_exact: the oracle's [Hz].
    seconds: run time of this mesh [s].
    """

    elements_per_bay: int
    corrected: bool
    mass_model: str
    at: tuple[ErrorAt, ...]
    whole_bay: ErrorAt
    pinned_pinned: float
    rail_on_pad: float
    pinned_pinned_eigenvalue: float
    pinned_pinned_exact: float
    rail_on_pad_exact: float
    seconds: float

    @property
    def pinned_pinned_error(self) -> float:
        """Relative error of the FE pinned-pinned peak [-]."""
        return self.pinned_pinned / self.pinned_pinned_exact - 1.0

    @property
    def pinned_pinned_eigenvalue_error(self) -> float:
        """Relative error of the FE one-bay pinned-pinned eigenfrequency [-]."""
        return self.pinned_pinned_eigenvalue / self.pinned_pinned_exact - 1.0

    @property
    def rail_on_pad_error(self) -> float:
        """Relative error of the FE rail-on-pad peak [-]."""
        return self.rail_on_pad / self.rail_on_pad_exact - 1.0

    @property
    def accepted(self) -> bool:
        """``|R/α − 1| ≤ 3 %`` at ``s = 0, bay/4, bay/2`` and both FE pinned-pinned
        frequencies (the peak on the finite mesh and the one-bay eigenvalue) within 1 %."""
        worst = max(self.at[TABLE_POSITIONS.index(q)].complex_error for q in (0.0, 0.25, 0.5))
        return (worst <= ACCEPT_RECEPTANCE
                and abs(self.pinned_pinned_error) <= ACCEPT_PINNED_PINNED
                and abs(self.pinned_pinned_eigenvalue_error) <= ACCEPT_PINNED_PINNED)


def frequencies(n: int = 400) -> np.ndarray:
    """``n`` log-spaced frequencies over 20–800 Hz [Hz]."""
    return np.geomspace(F_LO, F_HI, n)


def convergence(elements: tuple[int, ...] = (2, 4, 6, 8), mass_model: str = "timoshenko",
                n_bays: int = 60, n_freq: int = 400) -> list[MeshResult]:
    """:class:`MeshResult` for each ``elements_per_bay`` in ``elements``, without and with
    the static interior flexibility (in that order per mesh)."""
    base = FEDiscreteTrack(mass_model=mass_model)
    exact = oracle_track(base)
    bay = base.bay
    f = frequencies(n_freq)
    fracs = sorted(set(TABLE_POSITIONS) | set(BAY_POSITIONS))
    s = np.array([q * bay for q in fracs])
    alpha = np.stack([point_receptance(exact, f, float(v)) for v in s], axis=1)
    pp_exact, rop_exact = pinned_pinned_peak(exact), rail_on_pad_resonance(exact)
    f0 = pinned_pinned_frequency(exact)
    cols = {q: fracs.index(q) for q in fracs}
    bay_cols = [cols[q] for q in BAY_POSITIONS]
    out = []
    for epb in elements:
        t0 = time.perf_counter()
        rec = FEPointReceptance(epb, tuple(float(v) for v in s), n_bays, mass_model)
        R0 = rec(f)
        # both resonances are read on nodes (s = 0, bay/2 of an even mesh): g = 0 there
        pp = fe_peak(rec, cols[0.5], 0.7 * f0, 1.3 * f0)
        rop = fe_peak(rec, cols[0.0], 200.0, 800.0)
        pp_eig = fe_pinned_pinned_eigenvalue(epb, mass_model)
        t_common = time.perf_counter() - t0
        for corrected in (False, True):
            t1 = time.perf_counter()
            R = R0 + rec.flexibility[None, :] if corrected else R0
            at = tuple(band_errors(R[:, [cols[q]]], alpha[:, [cols[q]]], f, s[[cols[q]]])
                       for q in TABLE_POSITIONS)
            whole = band_errors(R[:, bay_cols], alpha[:, bay_cols], f, s[bay_cols])
            out.append(MeshResult(epb, corrected, mass_model, at, whole, pp, rop, pp_eig,
                                  pp_exact, rop_exact,
                                  t_common + time.perf_counter() - t1))
    return out


def format_table(results: list[MeshResult]) -> str:
    """The convergence tables as text."""
    r0 = results[0]
    heads = [f"s={q:g}bay" if q else "s=0" for q in TABLE_POSITIONS] + ["any s"]
    lines = [f"fe-discrete (mass_model {r0.mass_model!r}) against the exact periodic "
             f"Timoshenko rail, {F_LO:g}-{F_HI:g} Hz",
             f"exact: pinned-pinned {r0.pinned_pinned_exact:.3f} Hz (mid-bay peak of |a|), "
             f"rail-on-pad {r0.rail_on_pad_exact:.3f} Hz (peak over a sleeper)", ""]
    for title, key_e, key_f in (
            ("max |R/a - 1| [%] (at f [Hz])", "complex_error", "complex_f"),
            ("max ||R|/|a| - 1| [%] (at f [Hz])", "magnitude_error", "magnitude_f")):
        lines.append(title)
        lines.append(f"{'epb':>3} {'g':>3} " + " ".join(f"{h:>16}" for h in heads))
        for r in results:
            cells = [f"{100 * getattr(e, key_e):7.3f} ({getattr(e, key_f):5.0f})"
                     for e in (*r.at, r.whole_bay)]
            lines.append(f"{r.elements_per_bay:>3} {'yes' if r.corrected else 'no':>3} "
                         + " ".join(f"{c:>16}" for c in cells))
        lines.append("")
    lines.append("resonances [Hz] (errors [%]); 'any s' worst position [m]; accepted: "
                 f"|R/a-1| <= {100 * ACCEPT_RECEPTANCE:g} % at s = 0, bay/4, bay/2 and "
                 f"both pinned-pinned within {100 * ACCEPT_PINNED_PINNED:g} %")
    lines.append(f"{'epb':>3} {'g':>3} {'pinned-pinned':>20} {'pp bay eigenvalue':>20} "
                 f"{'rail-on-pad':>20} {'worst s':>8} {'accepted':>9} {'time':>6}")
    for r in results:
        lines.append(
            f"{r.elements_per_bay:>3} {'yes' if r.corrected else 'no':>3} "
            f"{r.pinned_pinned:9.2f} ({100 * r.pinned_pinned_error:+6.2f}) "
            f"{r.pinned_pinned_eigenvalue:9.2f} "
            f"({100 * r.pinned_pinned_eigenvalue_error:+6.2f}) "
            f"{r.rail_on_pad:9.2f} ({100 * r.rail_on_pad_error:+6.2f}) "
            f"{r.whole_bay.s:8.4f} {'yes' if r.accepted else 'no':>9} {r.seconds:5.1f}s")
    ok = [r for r in results if r.accepted]
    lines.append("")
    if ok:
        best = min(ok, key=lambda r: (r.elements_per_bay, r.corrected))
        lines.append(f"lowest mesh accepted: {best.elements_per_bay} elements per bay, "
                     f"{'with' if best.corrected else 'without'} the g correction")
        both = [r for r in ok if r.whole_bay.complex_error <= ACCEPT_RECEPTANCE]
        if both:
            b = min(both, key=lambda r: (r.elements_per_bay, r.corrected))
            lines.append(f"lowest mesh within {100 * ACCEPT_RECEPTANCE:g} % at every s "
                         f"of the bay as well: {b.elements_per_bay} elements per bay, "
                         f"{'with' if b.corrected else 'without'} the g correction")
    else:
        lines.append("no mesh tried is accepted")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the convergence tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", type=int, nargs="+", default=[2, 4, 6, 8],
                    help="elements per bay (even: a uniform mesh)")
    ap.add_argument("--mass-model", default="timoshenko", help="'timoshenko' or 'eq-6.4'")
    ap.add_argument("--bays", type=int, default=60, help="mesh length in bays")
    ap.add_argument("--frequencies", type=int, default=400, help="log-spaced, 20-800 Hz")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = convergence(tuple(args.elements), args.mass_model, args.bays, args.frequencies)
    print(format_table(res))
    print(f"({time.perf_counter() - t0:.1f} s in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
