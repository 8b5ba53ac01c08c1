"""Exact periodic steady state of the sleeper passing on ``fe-discrete`` (docs/model.md §8).

The linearised vehicle on linear Hertz springs rolling at constant speed ``c`` over the
periodic FE track (:class:`~taichi_rail.tracks.FEDiscreteTrack`: cells of one bay ``d``,
rail elements, pad, sleeper, ballast) is a linear system periodic in time with period
``T = d / c``. Its steady state on smooth rail is found here in the frequency domain,
exactly up to a stated truncation (harmonics, wavenumber quadrature), instead of the
first-order equivalent irregularity of :func:`analysis.frequency.sleeper_passing`.

Derivation (Floquet-Bloch; Sheng, Jones & Thompson 2005, J. Sound Vib. 282; Belotserkovskiy
1996, J. Sound Vib. 193). Track coordinate ``x`` with a sleeper at every ``k d``; cell ``k``
holds the DOFs from the rail node over sleeper ``k`` (``w, θ``, the sleeper ``z``) up to,
not including, the node over sleeper ``k + 1`` (``2 elements_per_bay + 1`` DOFs). Wheel
``j`` is at ``x_j(t) = c t + a_j`` and presses the rail with ``P_j(t) = Σ_n P_jn e^{i n Ω t}``,
``Ω = 2π c / d`` [rad/s] (``q_0 = 2π / d`` [rad/m] in space).

1. *One cell at each frequency.* In the steady state the picture repeats one cell further
   one period later: ``u_k(t) = u_0(t - k T)``, so the Fourier transforms in time obey
   ``û_k(ω) = e^{-i κ k d} û_0(ω)`` with ``κ = ω / c`` [rad/m]: at frequency ``ω`` the track
   moves as a Bloch wave of wavenumber ``ω / c``. Cell 0's equations become
   ``D_B(κ) û_0 = f̂_0`` with ``D_B(κ) = Σ_l (K_0l - ω² M_0l + i ω C_0l) e^{-i κ l d}``,
   ``ω = c κ``, the blocks ``_0l`` between cell 0 and cell ``l`` taken from the track's own
   assembled matrices (:meth:`~taichi_rail.tracks.FEDiscreteTrack.assemble`, ``l = -1, 0, 1``).
2. *The load.* With ``g(x)`` the contact weights of cell 0's DOFs at a point ``x`` (the
   element shape functions the time domain uses, cubic per element) and
   ``G(q) = ∫ g(x) e^{-i q x} dx`` (exact per element), the moving loads give
   ``f̂_0(ω) = (1/c) Σ_jn P_jn r_j(κ - n q_0)`` with ``r_j(q) = e^{i q a_j} G(q)``.
3. *The rail under the wheels.* ``w_i(t) = Σ_k g(x_i(t) - k d)ᵀ u_k(t)``; the sum over ``k``
   of the Bloch wave is quasi-periodic in ``x`` (space harmonics ``κ - m q_0``), and the
   time dependence collapses onto the harmonics ``m Ω``:
   ``w_im = Σ_jn A_im,jn P_jn`` with

       A_im,jn = (1 / 2π d) ∫_ℝ r_i(m q_0 - κ)ᵀ D_B(κ)⁻¹ r_j(κ - n q_0) dκ      [m/N].

   ``A_i0,j0`` at ``c → 0`` is the bay mean of the static deflection under a standing load.
4. *Harmonic balance.* With ``P_jn = P_s,j δ_n0 + p_jn`` (``p`` dynamic, ``P_s`` the static
   loads) and the linearised contact ``p_i = k_H,i (z_i - w_i)`` (``z_i`` the wheel,
   ``z_m = -R_vehicle(m Ω) p_m``; :func:`analysis.frequency.vehicle_receptance`):
   ``(R_vehicle(m Ω) + diag(1/k_H)) p_m + Σ_n A_mn p_n = -A_m0 P_s`` for ``m ≠ 0``; at
   ``m = 0`` the vehicle's statics ``K_v z̄ + W p_0 = 0`` (a free vehicle: ``K_v`` singular)
   with ``p_0 / k_H - Wᵀ z̄ + w_0 = w̄_s``, ``w̄_s`` the bay-mean static deflection under the
   standing loads (for a statically determinate vehicle, e.g. a two-wheel bogie, this gives
   ``p_0 = 0``). All harmonics ``|m|, |n| <= N`` are solved together (``P_-n = conj(P_n)``
   holds to round-off).

With the track's ``interior_flexibility`` the contact's own deflection ``g(x_i(t)) P_i(t)``
in the loaded element (static, in series with the Hertz spring, as in the time domain) is
added to ``w_i``: with ``ĝ_k`` the Fourier coefficients of the bay-periodic ``g``,
``A_im,in += ĝ_(m-n) e^{i (m-n) q_0 a_i}`` (:meth:`BlochCell.flexibility_harmonics`).

Nothing is first order: the parametric modulation of the receptance, the load's motion
(convection, Doppler) and the waves one wheel leaves under the next are all in ``A``. The
track is the infinite periodic mesh; the time domain's 42 m moving window has free ends
>= 15 m from the wheels, which, with its time step, leaves it within 0.12 % of this
solution (scripts/check_periodic_passing.py; halving the step moves it by 0.01-0.04 %).

Truncation (measured for ``bogie-ch6`` on the default track, tests/analysis/
test_periodic_passing.py):

* harmonics ``|n| <= N``, default all up to
  :data:`~analysis.frequency.SLEEPER_PASSING_MAX_FREQUENCY` (2 kHz; N = 60, 30, 20 at 20,
  40, 60 m/s), as the first-order model. The RMS grows by 1.2-2.6e-4 from 2 to 3 kHz
  and by 1.7-3.4e-4 from 2 to 4 kHz (20-60 m/s, both wheels); halving N (1 kHz) loses
  0.3-1 %;
* ``κ`` over ``±(N + KAPPA_EXTRA) q_0`` (outside the harmonics' span the integrand decays as
  ``κ⁻⁶``: ``|G| ~ q⁻²``, ``|D_B⁻¹| ~ ω⁻²``; at rest only as ``κ⁻⁴``, hence a wider range
  there): 8 zones leave < 5e-6 of the RMS;
* Gauss-Legendre panels (:data:`GAUSS_POINTS` points) no wider than
  :func:`panel_width_for`, bisected where ``D_B(κ)⁻¹`` is not integrated to
  :data:`KAPPA_TOLERANCE` of the static flexibility per unit ``κ`` (or
  :data:`KAPPA_REL_TOLERANCE` of the panel's own integral): its peaks are the track's Bloch
  resonances met by the line ``ω = c κ``, the sharpest the nearly undamped pinned-pinned
  mode (1017 Hz, ``κ d ≈ π``; at 20 m/s the line passes it at ``κ = 30.501 q_0`` and the
  peak is narrower than 0.005 rad/m). Tightening the tolerances 1000
  times, halving the panels or doubling the points changes the RMS by < 1e-8.

Cost: one ``(2 epb + 1)``-square solve per ``κ`` node (7 000-19 000 nodes) and complex
matrix products of ``(N + 1) n_w × (2N + 1) n_w`` over ``4 n_κ`` (the rail DOFs of a cell):
0.25, 0.5 and 1.7 s at 60, 40 and 20 m/s on one core (single-threaded BLAS; a threaded
BLAS on a busy 2-core machine is 3-10 times slower); the ``κ`` quadrature itself < 0.1 s.
For a statically indeterminate vehicle the bay-mean static deflection
(:func:`static_mean_deflection`) adds about as much again.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from taichi_rail.errors import ModelError
from taichi_rail.system import LinearSystem
from taichi_rail.tracks.fixed_mesh_description import flexibility_coefficients

from .passing_harmonics import (
    SLEEPER_PASSING_MAX_FREQUENCY,
    SleeperPassingWheel,
    vehicle_receptance,
)

KAPPA_EXTRA = 8
"""Brillouin zones ``q_0`` [rad/m] integrated beyond the highest harmonic's wavenumber
``N q_0`` on each side."""

PANEL_WIDTH = 4.0
"""Widest quadrature panel in ``κ`` [rad/m] (see :func:`panel_width_for`)."""

PANEL_PHASE = 8.0
"""Largest phase [rad] of ``e^{i q x}`` across a panel, ``x`` the farthest load point from
the cell's origin (:func:`panel_width_for`): 8 Gauss points integrate it to ~1e-10."""

GAUSS_POINTS = 8
"""Gauss-Legendre points per ``κ`` panel."""

KAPPA_TOLERANCE = 1e-6
"""Bisection test per panel: ``|I_halves - I_panel| <= tol · width · |D_B(0)⁻¹|_max``."""

KAPPA_REL_TOLERANCE = 1e-7
"""... or ``<= rel_tol · |I_halves|`` (a sharp resonance peak, :func:`kappa_quadrature`)."""

MAX_BISECTIONS = 24
"""Deepest bisection of a ``κ`` panel (a panel ``PANEL_WIDTH / 2²⁴`` wide)."""


def _exp_moments(z: np.ndarray, degree: int) -> np.ndarray:
    """``E_p(z) = ∫_0^1 ξ^p e^{-i z ξ} dξ`` for ``p = 0..degree``, (..., degree + 1).

    Recursion ``E_p = (p E_{p-1} - e^{-iz}) / (i z)`` for ``|z| > 2``, the power series
    ``Σ_k (-i z)^k / (k! (k + p + 1))`` (40 terms, error < 1e-30) below."""
    z = np.asarray(z, dtype=float)
    out = np.empty(z.shape + (degree + 1,), dtype=complex)
    big = np.abs(z) > 2.0
    zb = z[big]
    e = np.exp(-1j * zb)
    prev = (1.0 - e) / (1j * zb)
    out[big, 0] = prev
    for p in range(1, degree + 1):
        prev = (p * prev - e) / (1j * zb)
        out[big, p] = prev
    zs = z[~big]
    term = np.ones(zs.shape, dtype=complex)  # (-iz)^k / k!
    acc = np.zeros(zs.shape + (degree + 1,), dtype=complex)
    for k in range(40):
        acc += term[..., None] / (k + np.arange(degree + 1) + 1.0)
        term = term * (-1j * zs) / (k + 1)
    out[~big] = acc
    return out


@dataclass(frozen=True)
class BlochCell:
    """One bay of an :class:`~taichi_rail.tracks.FEDiscreteTrack` with its couplings.

    Attributes
    ----------
    bay: cell length ``d`` [m].
    blocks: ``{l: (M_0l, C_0l, K_0l)}`` for ``l = -1, 0, 1``, each ``(n_c, n_c)``: the rows
        of cell 0's DOFs and the columns of cell ``l``'s (kg, N s/m, N/m; rotations in the
        matching units), from the assembled matrices of an interior bay.
    element_x: left ends of the elements that carry cell 0's contact weights, relative to
        the sleeper [m], ``(n_e,)`` (the element left of the sleeper and the bay's own).
    element_length: their length ``l`` [m].
    coeffs: ``(n_e, n_c, 4)``: the contact weight of DOF ``a`` in element ``e`` is
        ``Σ_p coeffs[e, a, p] ξ^p``, ``ξ = (x - element_x[e]) / l``.
    interior: ``None``, or with the track's ``interior_flexibility`` the static flexibility
        of the loaded element in each of the bay's ``elements_per_bay`` elements (from the
        sleeper on), ``g = Σ_p interior[e, p] ξ^p`` [m/N], ``(epb, 7)``
        (:meth:`flexibility_harmonics`).
    """

    bay: float
    blocks: dict
    element_x: np.ndarray
    element_length: float
    coeffs: np.ndarray
    interior: np.ndarray | None = None

    @classmethod
    def from_track(cls, track) -> BlochCell:
        """The cell of ``track`` (a bay in the middle of its mesh; nominal supports)."""
        if getattr(track, "RECEPTANCE", None) != "bay-averaged":
            raise ModelError("track.model", getattr(track, "model", track),
                             "a discretely supported track (fe-discrete)")
        if track.n_sleepers < 5:
            raise ModelError("track.length", track.length, ">= 5 bays (an interior bay "
                             "and two neighbours each side)")
        asm = track.assemble()
        k = track.n_sleepers // 2
        first = asm.w_dofs[asm.sleeper_nodes[k]]
        nc = int(asm.w_dofs[asm.sleeper_nodes[k + 1]] - first)

        def block(A: np.ndarray, l: int) -> np.ndarray:
            return A[first:first + nc, first + l * nc:first + (l + 1) * nc].copy()

        if any(np.any(block(A, l)) for A in (asm.M, asm.C, asm.K) for l in (-2, 2)):
            raise ModelError("track.elements_per_bay", track.elements_per_bay,
                             "a mesh whose bays couple only to their neighbours")

        blocks = {l: (block(asm.M, l), block(asm.C, l), block(asm.K, l)) for l in (-1, 0, 1)}
        x0 = float(asm.sleeper_x[k])
        L = track.bay / track.elements_per_bay
        ex = L * np.arange(-1, track.elements_per_bay)
        xi = np.linspace(0.0, 1.0, 6)[1:-1]  # inside each element: no node ambiguity
        V = xi[:, None] ** np.arange(4)
        coeffs = np.zeros((ex.size, nc, 4))
        for e, left in enumerate(ex):
            dofs, w = track.contact_weights(x0 + left + L * xi)
            vals = np.zeros((xi.size, nc))
            for q in range(xi.size):
                loc = dofs[q] - first
                on = (loc >= 0) & (loc < nc)
                vals[q, loc[on]] += w[q, on]
            coeffs[e] = np.linalg.lstsq(V, vals, rcond=None)[0].T
        interior = None
        if getattr(track, "interior_flexibility", False):
            interior = np.stack([flexibility_coefficients(
                lambda z, left=left: track.local_flexibility(x0 + left + L * z))
                for left in L * np.arange(track.elements_per_bay)])
        return cls(float(track.bay), blocks, ex, float(L), coeffs, interior)

    @property
    def n_dof(self) -> int:
        """DOFs per cell ``2 elements_per_bay + 1``."""
        return self.blocks[0][0].shape[0]

    @property
    def q0(self) -> float:
        """``2π / bay`` [rad/m]."""
        return 2.0 * np.pi / self.bay

    def load_transform(self, q: np.ndarray) -> np.ndarray:
        """``G(q) = ∫ g(x) e^{-i q x} dx`` [m] for wavenumbers ``q`` [rad/m], (..., n_c)."""
        q = np.asarray(q, dtype=float)
        L = self.element_length
        E = _exp_moments(q * L, 3)  # (..., 4)
        out = np.zeros(q.shape + (self.n_dof,), dtype=complex)
        for e, left in enumerate(self.element_x):
            out += (L * np.exp(-1j * q * left))[..., None] * (E @ self.coeffs[e].T)
        return out

    def flexibility_harmonics(self, k: np.ndarray) -> np.ndarray:
        """Fourier coefficients ``ĝ_k = (1/d) ∫_0^d g(x) e^{-i k q_0 x} dx`` [m/N] of the
        bay-periodic interior flexibility (``x`` from a sleeper) for integers ``k`` (any
        shape; exact per element: :func:`_exp_moments`); zeros without one."""
        k = np.asarray(k)
        if self.interior is None:
            return np.zeros(k.shape, dtype=complex)
        q = k * self.q0
        L = self.element_length
        E = _exp_moments(q * L, self.interior.shape[1] - 1)
        out = np.zeros(k.shape, dtype=complex)
        for e, c in enumerate(self.interior):
            out += L * np.exp(-1j * q * (e * L)) * (E @ c)
        return out / self.bay

    def dynamic_stiffness(self, kappa: np.ndarray, speed: float) -> np.ndarray:
        """Bloch dynamic stiffness ``D_B(κ)`` at ``ω = c κ``, (n_κ, n_c, n_c)."""
        kappa = np.atleast_1d(np.asarray(kappa, dtype=float))
        w = (speed * kappa)[:, None, None]
        D = np.zeros((kappa.size, self.n_dof, self.n_dof), dtype=complex)
        for l, (M, C, K) in self.blocks.items():
            D += (K[None] - w**2 * M[None] + 1j * w * C[None]) * np.exp(
                -1j * kappa * l * self.bay)[:, None, None]
        return D

    def flexibility(self, kappa: np.ndarray, speed: float) -> np.ndarray:
        """``D_B(κ)⁻¹`` [m/N], (n_κ, n_c, n_c)."""
        return np.linalg.inv(self.dynamic_stiffness(kappa, speed))

    @cached_property
    def contact_dofs(self) -> np.ndarray:
        """Cell DOFs with a contact weight (rail ``w, θ``; not the sleeper), (n,) int."""
        return np.flatnonzero(np.any(self.coeffs != 0.0, axis=(0, 2)))

    @cached_property
    def static_scale(self) -> float:
        """Largest entry of ``|D_B(0)⁻¹|`` at rest between contact DOFs [m/N] (tolerance
        scale)."""
        F = self.flexibility(np.zeros(1), 0.0)[0]
        return float(np.max(np.abs(F[np.ix_(self.contact_dofs, self.contact_dofs)])))


def kappa_quadrature(cell: BlochCell, speed: float, limit: float, *,
                     panel_width: float = PANEL_WIDTH, points: int = GAUSS_POINTS,
                     tol: float = KAPPA_TOLERANCE, rel_tol: float = KAPPA_REL_TOLERANCE
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [rad/m] and weights of the ``κ`` quadrature over ``[-limit, limit]``.

    Composite Gauss-Legendre (``points`` per panel) on panels at most ``panel_width``
    [rad/m] wide, each bisected (at most :data:`MAX_BISECTIONS` times) until the integral
    of ``D_B(κ)⁻¹`` (contact DOFs) over it agrees with the sum over its halves to
    ``tol · width · static_scale`` or to ``rel_tol`` of itself (an isolated, nearly
    undamped resonance, resolved down to the round-off of ``D_B⁻¹`` there).
    """
    xg, wg = np.polynomial.legendre.leggauss(points)
    n0 = max(1, int(np.ceil(2.0 * limit / panel_width)))
    edges = np.linspace(-limit, limit, n0 + 1)
    lo, hi = edges[:-1], edges[1:]
    scale = tol * cell.static_scale
    sub = np.ix_(cell.contact_dofs, cell.contact_dofs)

    def panel_integrals(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        k = (mid[:, None] + half[:, None] * xg[None, :]).ravel()
        F = cell.flexibility(k, speed)[(slice(None),) + sub].reshape(a.size, points, -1)
        return np.einsum("p,pgk->pk", half, wg[None, :, None] * F)

    done_lo, done_hi = [], []
    whole = panel_integrals(lo, hi)
    for _ in range(MAX_BISECTIONS + 1):
        mid = 0.5 * (lo + hi)
        left, right = panel_integrals(lo, mid), panel_integrals(mid, hi)
        halves = left + right
        err = np.max(np.abs(halves - whole), axis=1)
        ok = (err <= scale * (hi - lo)) | (err <= rel_tol * np.max(np.abs(halves), axis=1))
        # an accepted panel keeps its halves (the better estimate)
        done_lo += [lo[ok], mid[ok]]
        done_hi += [mid[ok], hi[ok]]
        bad = ~ok
        if not bad.any():
            break
        lo, hi = np.concatenate([lo[bad], mid[bad]]), np.concatenate([mid[bad], hi[bad]])
        whole = np.concatenate([left[bad], right[bad]])
    else:
        done_lo.append(lo)
        done_hi.append(hi)
    a, b = np.concatenate(done_lo), np.concatenate(done_hi)
    order = np.argsort(a)
    a, b = a[order], b[order]
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    nodes = (mid[:, None] + half[:, None] * xg[None, :]).ravel()
    weights = (half[:, None] * wg[None, :]).ravel()
    return nodes, weights


def panel_width_for(positions: np.ndarray, bay: float) -> float:
    """Widest ``κ`` panel [rad/m]: :data:`PANEL_PHASE` over the largest distance from the
    cell's origin that the load vectors carry (``max |a_j|`` plus a bay), at most
    :data:`PANEL_WIDTH`."""
    reach = float(np.max(np.abs(positions))) + bay
    return min(PANEL_WIDTH, PANEL_PHASE / reach)


def passing_operator(cell: BlochCell, speed: float, positions: np.ndarray, harmonics: int,
                     *, extra: int = KAPPA_EXTRA, chunk: int = 2048, **quad
                     ) -> np.ndarray:
    """The harmonic-balance track operator ``A_im,jn`` [m/N] (step 3 of the module notes).

    With ``R_jn(κ) = r_j(κ - n q_0)`` and ``r_j(-q) = conj(r_j(q))`` (``g`` is real),
    ``A_im,jn = (1 / 2π d) ∫ conj(R_im)ᵀ D_B⁻¹ R_jn dκ``: one complex matrix product over
    the ``κ`` nodes, rows ``m >= 0`` only (``A_-m,-n = conj(A_m,n)``).

    Parameters
    ----------
    cell: the track's :class:`BlochCell`. speed: ``c`` [m/s] (>= 0).
    positions: wheel offsets ``a_j`` [m] along the track, (n_w,).
    harmonics: ``N``; harmonics ``m, n = -N..N``.
    extra: Brillouin zones beyond ``N q_0`` in the ``κ`` range.
    chunk: ``κ`` nodes per matrix product. quad: passed to :func:`kappa_quadrature`
        (default panel width :func:`panel_width_for`).

    Returns
    -------
    A: ``(2N + 1, n_w, 2N + 1, n_w)`` complex, index ``[m + N, i, n + N, j]``: rail
    deflection harmonic ``m`` under wheel ``i`` per unit force harmonic ``n`` at wheel ``j``.
    """
    a = np.asarray(positions, dtype=float)
    nw, N, q0 = a.size, int(harmonics), cell.q0
    quad.setdefault("panel_width", panel_width_for(a, cell.bay))
    kap, wk = kappa_quadrature(cell, speed, (N + extra) * q0, **quad)
    h = np.arange(-N, N + 1)
    nh = h.size
    cd = cell.contact_dofs
    nc = cd.size
    sub = np.ix_(cd, cd)
    nr = (N + 1) * nw  # rows m >= 0
    out = np.zeros((nr, nh * nw), dtype=complex)
    head = np.exp(-1j * q0 * h[:, None] * a[None, :])  # e^{-i n q0 a_j}, (nh, nw)
    for s in range(0, kap.size, chunk):
        k, w = kap[s:s + chunk], wk[s:s + chunk]
        G = cell.load_transform(k[:, None] - h[None, :] * q0)[..., cd]  # (K, nh, nc)
        ph = np.exp(1j * k[:, None] * a[None, :])[:, None, :] * head[None]  # (K, nh, nw)
        R = (G.transpose(0, 2, 1)[:, :, :, None] * ph[:, None, :, :]).reshape(
            k.size, nc, nh * nw)  # R[k, a, (n, j)]
        Dinv = cell.flexibility(k, speed)[(slice(None),) + sub]
        Z = (Dinv @ R) * w[:, None, None]
        out += R[:, :, N * nw:].reshape(k.size * nc, nr).conj().T @ Z.reshape(
            k.size * nc, nh * nw)
    out /= 2.0 * np.pi * cell.bay
    top = out.reshape(N + 1, nw, nh, nw)
    A = np.empty((nh, nw, nh, nw), dtype=complex)
    A[N:] = top
    A[:N] = np.conj(top[1:][::-1, :, ::-1, :])  # A[-m, :, -n, :] = conj(A[m, :, n, :])
    if cell.interior is not None:
        # g(x_i(t)) P_i(t) in series with each contact: the bay-periodic modulation
        # g(c t + a_i) = Σ_k ĝ_k e^{i k q0 a_i} e^{i k Ω t} takes force harmonic n of wheel i
        # to deflection harmonic m = n + k of the same wheel
        k = h[:, None] - h[None, :]
        gk = cell.flexibility_harmonics(k)
        for i in range(nw):
            A[:, i, :, i] += gk * np.exp(1j * k * q0 * a[i])
    return A


def static_mean_deflection(cell: BlochCell, positions: np.ndarray, loads: np.ndarray,
                           *, extra: int = 40) -> np.ndarray:
    """Bay mean of the static rail deflection under each wheel [m], (n_w,), with the loads
    ``loads`` [N] standing (``A_i0,j0`` at ``c = 0``, ``κ`` over ``±extra q_0``)."""
    A = passing_operator(cell, 0.0, positions, 0, extra=extra)
    return np.real(A[0, :, 0, :] @ np.asarray(loads, dtype=float))


def _determinate(K: np.ndarray, W: np.ndarray) -> bool:
    """Whether the vehicle's statics fix its mean contact forces: the rigid-body modes
    ``Φ`` of ``K`` (a free vehicle) see every wheel independently (``rank Φᵀ W = n_w``), so
    ``Φᵀ W p_0 = 0`` forces ``p_0 = 0``."""
    lam, vec = np.linalg.eigh(0.5 * (K + K.T))
    rigid = vec[:, np.abs(lam) <= 1e-9 * np.max(np.abs(lam))]
    return rigid.shape[1] >= W.shape[1] and np.linalg.matrix_rank(rigid.T @ W) == W.shape[1]


def default_harmonics(speed: float, bay: float) -> int:
    """Harmonics up to :data:`~analysis.frequency.SLEEPER_PASSING_MAX_FREQUENCY` (>= 1)."""
    return max(1, int(SLEEPER_PASSING_MAX_FREQUENCY * bay / speed))


def periodic_harmonics(lin: LinearSystem, track, harmonics: int | None = None, *,
                       cell: BlochCell | None = None, **kw
                       ) -> tuple[np.ndarray, np.ndarray, float]:
    """Contact-force and moving-load deflection harmonics of the periodic steady state.

    Parameters
    ----------
    lin: the linearised system (vehicle with matrices, ``lin.speed`` > 0).
    track: an ``fe-discrete`` track. harmonics: ``N`` (default :func:`default_harmonics`).
    cell: a prebuilt :class:`BlochCell` of ``track``. kw: passed to :func:`passing_operator`.

    Returns
    -------
    P: dynamic contact-force harmonics ``p_n`` [N], ``(2N + 1, n_w)``, ``n = -N..N``.
    w_static: rail deflection harmonics under the static loads moving alone [m], same shape.
    frequency: ``c / bay`` [Hz].
    """
    if lin.prescribed:
        raise ModelError("vehicle.preset", "moving-force", "a vehicle with a contact law")
    cell = cell if cell is not None else BlochCell.from_track(track)
    c = float(lin.speed)
    if not c > 0.0:
        raise ModelError("run.speed", c, "> 0 m/s")
    d = cell.bay
    N = default_harmonics(c, d) if harmonics is None else int(harmonics)
    if N < 1:
        raise ModelError("harmonics", harmonics, ">= 1")
    v = lin.vehicle
    nw = lin.n_wheels
    a = np.asarray(v.wheel_x, dtype=float)
    a = a - 0.5 * (a.max() + a.min())  # a common shift only rotates the phases
    Ps = np.asarray(lin.static_loads, dtype=float)
    A = passing_operator(cell, c, a, N, **kw)  # (nh, nw, nh, nw)
    nh = 2 * N + 1
    h = np.arange(-N, N + 1)
    Om = 2.0 * np.pi * c / d
    rhs_w = A[:, :, N, :] @ Ps  # (nh, nw): deflection under the moving static loads
    nv = v.n_dof
    n = nh * nw
    big = np.zeros((n + nv, n + nv), dtype=complex)
    big[:n, :n] = A.reshape(n, n)
    rhs = np.zeros(n + nv, dtype=complex)
    rhs[:n] = -rhs_w.ravel()
    inv_k = np.diag(1.0 / np.asarray(lin.k_H, dtype=float))
    nz = h != 0
    Rv = vehicle_receptance(lin, Om * h[nz])  # (nh - 1, nw, nw)
    for r, m in enumerate(np.flatnonzero(nz)):
        sl = slice(m * nw, (m + 1) * nw)
        big[sl, sl] += Rv[r] + inv_k
    # m = 0: vehicle statics K_v z + W p_0 = 0; p_0/k_H - Wᵀ z + w_0 = mean static deflection
    W = np.zeros((nv, nw))
    W[v.wheel_dofs, np.arange(nw)] = 1.0
    s0 = slice(N * nw, (N + 1) * nw)
    big[s0, s0] += inv_k
    big[s0, n:] = -W.T
    big[n:, s0] = W
    big[n:, n:] = v.K
    if not _determinate(v.K, W):  # else p_0 = 0 whatever the mean deflection
        rhs[s0] += static_mean_deflection(cell, a, Ps)
    sol = np.linalg.solve(big, rhs)
    P = sol[:n].reshape(nh, nw)
    return P, rhs_w, c / d


def periodic_sleeper_passing(lin: LinearSystem, track, harmonics: int | None = None,
                             **kw) -> tuple[SleeperPassingWheel, ...]:
    """Sleeper-passing harmonic of every wheel from the exact periodic steady state.

    The drop-in counterpart of :func:`analysis.frequency.sleeper_passing` (same result
    type): the linearised vehicle on linear Hertz springs over the infinite periodic FE track,
    solved by harmonic balance with the Floquet-Bloch track operator (module notes).

    Parameters
    ----------
    lin: the linearised system. track: an ``fe-discrete`` track.
    harmonics: ``N`` harmonics of the sleeper-passing frequency ``c / bay`` kept in the
        balance and summed in the RMS; default all up to
        :data:`~analysis.frequency.SLEEPER_PASSING_MAX_FREQUENCY` (2 kHz, at least one).
    kw: truncation of the ``κ`` quadrature (:func:`passing_operator`).

    Returns
    -------
    One :class:`~analysis.frequency.SleeperPassingWheel` per wheel: ``rms`` about the mean
    [N], ``amplitudes`` of harmonics ``1..N`` [N], ``frequency`` ``c / bay`` [Hz];
    ``irregularity``: amplitudes of the rail deflection under the wheel with the static loads
    moving alone (no vehicle feedback; the moving-load counterpart of the equivalent
    irregularity) [m].
    """
    P, w_s, f = periodic_harmonics(lin, track, harmonics, **kw)
    N = (P.shape[0] - 1) // 2
    amp = 2.0 * np.abs(P[N + 1:])  # (N, nw); P_-n = conj(P_n)
    rms = np.sqrt(0.5 * np.sum(amp**2, axis=0))
    irr = 2.0 * np.abs(w_s[N + 1:])
    return tuple(SleeperPassingWheel(float(rms[j]), tuple(float(x) for x in amp[:, j]), f,
                                     tuple(float(x) for x in irr[:, j]))
                 for j in range(lin.n_wheels))
