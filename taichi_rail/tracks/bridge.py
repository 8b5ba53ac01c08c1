"""Simply supported Euler–Bernoulli bridge beam on a fixed finite-element mesh (thesis Ch. 7).

docs/model.md §5.5: a simply supported beam of ``elements`` equal cubic Hermite (Euler–Bernoulli)
elements, consistent mass, rigid approaches, undamped by default. Two DOFs per node,
deflection ``w`` [m] (downward positive, docs/model.md §1) and slope ``θ = dw/dx`` [rad]; the
deflection DOFs of the two support nodes are removed (w = 0 there), so the model has
``2·elements`` DOFs ordered ``θ0, w1, θ1, …, w_{n−1}, θ_{n−1}, θn``.

Defaults are the short-span bridge of Table 7.1 (span 10 m, E 210 GPa, I 0.014 m⁴, μ 1.2e4
kg/m, 24 elements, f1 = 7.78 Hz); the 35 m and 70 m spans use I = 0.514 and 3.214 m⁴ and the
§7.3 case study span 30 m, E 2.943e10, I 3.81, μ 3.4088e4 with 26 elements.

Unlike the co-moving tracks, the bridge mesh is fixed in space, so :meth:`matrices` (the
co-moving interface) is not provided; the track describes itself to the integrators by
:meth:`fixed_mesh`. With ``with_track=True`` the rail, pads, sleepers and ballast of §7.4 lie
on the beam as one fixed mesh (:mod:`~taichi_rail.tracks.track_on_bridge`).

Impact factor (docs/model.md §5.5): max dynamic mid-span deflection / :meth:`static_midspan_max`,
the maximum static mid-span deflection over all positions of the same axle group.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import linalg, optimize

from ..errors import ModelError, check_positive
from .base import TrackModel, parameter
from .fixed_mesh_description import (
    FixedMesh,
    euler_flexibility_coefficients,
    hermite_coefficients,
    hermite_element,
)


@dataclass(frozen=True)
class MovingForceResponse:
    """Mid-span history of a moving-force passage (:meth:`BridgeTrack.moving_force_response`).

    Attributes
    ----------
    time: times [s], shape (n,); t = 0 when the leading axle enters the span.
    midspan_deflection: mid-span deflection [m], downward positive, shape (n,).
    midspan_moment: mid-span bending moment M = −EI w″ [N m], sagging positive, shape (n,).
    """

    time: np.ndarray
    midspan_deflection: np.ndarray
    midspan_moment: np.ndarray


@dataclass(frozen=True)
class BridgeTrack(TrackModel):
    """Simply supported Euler–Bernoulli FE bridge beam (docs/model.md §5.5, thesis Ch. 7).

    Attributes
    ----------
    span: span L [m]. E: Young's modulus [Pa]. I: second moment of area [m⁴].
    mu: mass per length [kg/m]. elements: number of equal beam elements [-].
    damping_ratio: ζ [-]; when > 0, Rayleigh damping C = a0 M + a1 K with ratio ζ in modes
        1 and 2, a0 = 2ζω1ω2/(ω1 + ω2) [1/s], a1 = 2ζ/(ω1 + ω2) [s].
    with_track: the track on the bridge of §7.4 (:mod:`~taichi_rail.tracks.track_on_bridge`):
        an Euler rail on pads, sleepers and ballast, ``approach`` past each abutment.
    approach, bay: rail length past each abutment [m] (9.2), sleeper spacing [m] (0.6).
    rail_EI [N m²], rail_mu [kg/m]: the rail (Table 6.1: 2.07e11 × 2.35e-5, 56).
    k_pad, k_ballast [N/m], m_sleeper [kg]: 4.0e8, 6.32e7, 250 (undamped, §7.4).
    elements_per_bay: rail elements per bay [-] (even; 2 is the thesis's half-bay mesh).
    """

    span: float = parameter(10.0, "m", "bridge span (simply supported)")
    E: float = parameter(210e9, "Pa", "Young's modulus")
    I: float = parameter(0.014, "m^4", "second moment of area")
    mu: float = parameter(1.2e4, "kg/m", "mass per length")
    elements: int = parameter(24, "-", "number of Euler beam elements")
    damping_ratio: float = parameter(0.0, "-", "Rayleigh damping ratio in modes 1 and 2")
    with_track: bool = parameter(False, "-", "the track on the bridge (thesis §7.4)")
    approach: float = parameter(9.2, "m", "rail past each abutment (with_track)")
    bay: float = parameter(0.6, "m", "sleeper spacing (with_track)")
    rail_EI: float = parameter(2.07e11 * 2.35e-5, "N m^2", "rail bending stiffness (with_track)")
    rail_mu: float = parameter(56.0, "kg/m", "rail mass per length (with_track)")
    k_pad: float = parameter(4.0e8, "N/m", "rail pad stiffness (with_track)")
    k_ballast: float = parameter(6.32e7, "N/m", "ballast stiffness per sleeper (with_track)")
    m_sleeper: float = parameter(250.0, "kg", "sleeper mass (with_track)")
    elements_per_bay: int = parameter(2, "-", "rail elements per sleeper bay, even "
                                      "(with_track)")
    interior_flexibility: bool = parameter(True, "-", "the loaded element's static "
                                           "interior flexibility in series with the Hertz "
                                           "contact (docs/model.md §5.5; the thesis: false)")

    model = "bridge"
    DEFECTS = ("wheel-flat", "dipped-joint")
    OUTPUTS = ("bridge_deflection_max", "bridge_moment_max", "impact_factor",
               "impact_factor_moment")
    RECEPTANCE = "none"
    DEFAULT_INTEGRATOR = "newmark"
    source = ("Hegarty 2007 Ch. 7, Table 7.1 (short span; 35 m: I 0.514, 70 m: I 3.214 m^4), "
              "docs/model.md §5.5")

    def __post_init__(self) -> None:
        check_positive("track.span", self.span, "m")
        check_positive("track.E", self.E, "Pa")
        check_positive("track.I", self.I, "m^4")
        check_positive("track.mu", self.mu, "kg/m")
        if (isinstance(self.elements, bool) or not isinstance(self.elements, (int, np.integer))
                or self.elements < 2):
            raise ModelError("track.elements", self.elements, "an integer >= 2")
        z = check_positive("track.damping_ratio", self.damping_ratio, "-", allow_zero=True)
        if z >= 1.0:
            raise ModelError("track.damping_ratio", self.damping_ratio,
                             "a finite number in [0, 1) [-]")
        if not isinstance(self.with_track, (bool, np.bool_)):
            raise ModelError("track.with_track", self.with_track, "True or False")
        if not isinstance(self.interior_flexibility, (bool, np.bool_)):
            raise ModelError("track.interior_flexibility", self.interior_flexibility,
                             "True or False")
        epb = self.elements_per_bay
        if (isinstance(epb, bool) or not isinstance(epb, (int, np.integer)) or epb < 2
                or epb % 2):
            raise ModelError("track.elements_per_bay", epb,
                             "an even integer >= 2 (a rail node over every sleeper)")
        for key, unit in (("approach", "m"), ("bay", "m"), ("rail_EI", "N m^2"),
                          ("rail_mu", "kg/m"), ("k_pad", "N/m"), ("k_ballast", "N/m"),
                          ("m_sleeper", "kg")):
            check_positive(f"track.{key}", getattr(self, key), unit)


    # ------------------------------------------------------------------ geometry and DOFs
    @property
    def EI(self) -> float:
        """Bending stiffness EI [N m²]."""
        return float(self.E) * float(self.I)

    @property
    def element_length(self) -> float:
        """Element length h = span / elements [m]."""
        return float(self.span) / int(self.elements)

    @property
    def n_dof(self) -> int:
        """Number of free DOFs, 2·elements."""
        return 2 * int(self.elements)

    def node_positions(self) -> np.ndarray:
        """Node coordinates [m] from the left support, shape (elements + 1,)."""
        return np.linspace(0.0, float(self.span), int(self.elements) + 1)

    def _free_index(self) -> np.ndarray:
        """Map full DOF index (2 per node) → free DOF index, −1 for the removed ones."""
        n_full = 2 * (int(self.elements) + 1)
        idx = np.full(n_full, -1)
        keep = np.setdiff1d(np.arange(n_full), [0, n_full - 2])
        idx[keep] = np.arange(keep.size)
        return idx

    def dof_labels(self) -> tuple[str, ...]:
        """A label per free DOF (``bridge.w[i]``, ``bridge.theta[i]`` by node i)."""
        labels = []
        for i in range(int(self.elements) + 1):
            if 0 < i < int(self.elements):
                labels.append(f"bridge.w[{i}]")
            labels.append(f"bridge.theta[{i}]")
        return tuple(labels)

    # ------------------------------------------------------------------ matrices
    def element_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Consistent mass [kg, kg m, kg m²] and stiffness [N/m, N, N m] of one element,
        DOFs (w_a, θ_a, w_b, θ_b), shape (4, 4) each (cubic Hermite interpolation)."""
        return hermite_element(self.EI, float(self.mu), self.element_length)

    def _mass_stiffness(self) -> tuple[np.ndarray, np.ndarray]:
        ne = int(self.elements)
        n_full = 2 * (ne + 1)
        M = np.zeros((n_full, n_full))
        K = np.zeros((n_full, n_full))
        m, k = self.element_matrices()
        for e in range(ne):
            s = slice(2 * e, 2 * e + 4)
            M[s, s] += m
            K[s, s] += k
        keep = self._free_index() >= 0
        return M[np.ix_(keep, keep)], K[np.ix_(keep, keep)]

    def rayleigh_coefficients(self) -> tuple[float, float]:
        """(a0 [1/s], a1 [s]) of C = a0 M + a1 K giving ``damping_ratio`` in modes 1, 2."""
        z = float(self.damping_ratio)
        if z == 0.0:
            return 0.0, 0.0
        w1, w2 = 2 * np.pi * self.natural_frequencies(2)
        return 2 * z * w1 * w2 / (w1 + w2), 2 * z / (w1 + w2)

    def fe_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mass [kg], damping [N s/m] and stiffness [N/m] matrices of the free DOFs,
        shape (2·elements, 2·elements) each (rotational entries in the matching units)."""
        M, K = self._mass_stiffness()
        a0, a1 = self.rayleigh_coefficients()
        return M, a0 * M + a1 * K, K

    def natural_frequencies(self, n: int = 1) -> np.ndarray:
        """The ``n`` lowest natural frequencies [Hz] of the FE beam, shape (n,).

        Closed form for comparison: f_j = (j²π/2L²)√(EI/μ)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (
                1 <= n <= self.n_dof):
            raise ModelError("n", n, f"an integer in [1, {self.n_dof}]")
        M, K = self._mass_stiffness()
        lam = linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, int(n) - 1])
        return np.sqrt(lam) / (2 * np.pi)

    # ------------------------------------------------------------------ time domain
    @property
    def discrete_supports(self) -> bool:
        """The track on the bridge rests on sleepers; the bare deck has no rail."""
        return bool(self.with_track)

    def fixed_mesh(self):
        """The :class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh` of the bridge for the
        integrators.

        The wheels are on the deck for ``0 <= x < span`` and on rigid approaches elsewhere.
        With ``interior_flexibility`` the loaded element's static flexibility (the Euler
        element clamped at both nodes, ``a³ b³ / (3 EI l³)``, of the rail with the track,
        else of the deck) is in series with each wheel's Hertz contact.
        The bridge state is the live-load response: its own weight is left out (the model
        is linear, so the dead-load deflection only adds a constant). Probes: mid-span
        deflection [m] and mid-span sagging moment [N m]; the rail moment at the wheels is
        the bridge moment under them.
        """
        if self.with_track:
            from .track_on_bridge import track_on_bridge_mesh

            mesh = track_on_bridge_mesh(self)
            EI = float(self.rail_EI)
        else:
            mesh = self._deck_mesh()
            EI = self.EI
        if self.interior_flexibility:  # the Euler element clamped at its nodes, in series
            mesh = replace(mesh, flexibility_coeffs=euler_flexibility_coefficients(
                EI, mesh.element_length))
        return mesh

    def _deck_mesh(self) -> FixedMesh:
        """The deck alone as the wheels' mesh (:meth:`fixed_mesh` without the track)."""
        M, C, K = self.fe_matrices()
        h = self.element_length
        ne = int(self.elements)
        idx = self._free_index()
        dofs = np.stack([idx[2 * e:2 * e + 4] for e in range(ne)])
        EI = self.EI
        # M(ξ) = -EI w'' with w'' from the Hermite functions: a + b ξ per DOF
        moment = -EI * np.array([[-6.0 / h**2, 12.0 / h**2], [-4.0 / h, 6.0 / h],
                                 [6.0 / h**2, -12.0 / h**2], [-2.0 / h, 6.0 / h]])
        wd, ww = self.midspan_weights()
        md, mw = self.midspan_moment_weights()
        return FixedMesh(M=M, K=K, C=C, gravity=np.zeros(self.n_dof), x_start=0.0,
                         element_length=h, element_dofs=dofs,
                         shape_coeffs=hermite_coefficients(h), moment_coeffs=moment,
                         probes=(("bridge_deflection", np.asarray(wd), np.asarray(ww)),
                                 ("bridge_moment", np.asarray(md), np.asarray(mw))))

    # ------------------------------------------------------------------ interpolation
    def _locate(self, x: float) -> tuple[int, float]:
        xv = float(x)
        if not (np.isfinite(xv) and -1e-12 * self.span <= xv <= self.span * (1 + 1e-12)):
            raise ModelError("x", x, f"a position on the span, 0 <= x <= {self.span} [m]")
        h = self.element_length
        e = min(int(np.floor(xv / h)), int(self.elements) - 1)
        e = max(e, 0)
        return e, min(max((xv - e * h) / h, 0.0), 1.0)

    def _element_free_dofs(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        idx = self._free_index()[2 * e:2 * e + 4]
        return idx, idx >= 0

    def shape_functions(self, x: float) -> tuple[np.ndarray, np.ndarray]:
        """Deflection at ``x`` [m] as a weighted sum of DOFs: ``w(x) = weights @ u[dofs]``.

        Cubic Hermite shape functions of the element containing x (at a node, the element
        to its right; the last element at x = span). The consistent nodal load vector of a
        unit downward point force at x has the same weights on the same DOFs. Support DOFs
        (removed) are left out, so 3 or 4 entries are returned.

        Returns
        -------
        dofs: free DOF indices, int, shape (k,). weights: [-] on deflections, [m] on slopes,
        shape (k,).
        """
        e, xi = self._locate(x)
        h = self.element_length
        N = np.array([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                      3 * xi**2 - 2 * xi**3, h * (-xi**2 + xi**3)])
        idx, ok = self._element_free_dofs(e)
        return idx[ok], N[ok]

    def shape_vector(self, x: float) -> np.ndarray:
        """Dense form of :meth:`shape_functions`: S with w(x) = S @ u, shape (n_dof,)."""
        S = np.zeros(self.n_dof)
        dofs, w = self.shape_functions(x)
        S[dofs] = w
        return S

    def midspan_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`shape_functions` at mid-span (a single deflection DOF for even
        ``elements``)."""
        return self.shape_functions(0.5 * self.span)

    def _curvature_weights(self, e: int, xi: float) -> np.ndarray:
        h = self.element_length
        return np.array([(-6 + 12 * xi) / h**2, (-4 + 6 * xi) / h,
                         (6 - 12 * xi) / h**2, (-2 + 6 * xi) / h])

    def midspan_moment_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Mid-span bending moment M = −EI w″ [N m] (sagging positive with w downward) as
        ``weights @ u[dofs]``.

        w″ is the second derivative of the element's cubic interpolation. When mid-span is
        a node (even ``elements``) the two adjacent elements' values are averaged; they are
        equal for a static solution under nodal point loads, where the FE solution is exact.

        Returns
        -------
        dofs: free DOF indices, shape (k,). weights [N m per unit DOF], shape (k,).
        """
        xm = 0.5 * self.span
        h = self.element_length
        C = np.zeros(self.n_dof)
        s = xm / h
        if abs(s - round(s)) < 1e-9:
            i = int(round(s))
            parts = [(i - 1, 1.0), (i, 0.0)]
            share = 0.5
        else:
            e, xi = self._locate(xm)
            parts, share = [(e, xi)], 1.0
        for e, xi in parts:
            idx, ok = self._element_free_dofs(e)
            C[idx[ok]] += share * self._curvature_weights(e, xi)[ok]
        C *= -self.EI
        dofs = np.flatnonzero(C)
        return dofs, C[dofs]

    # ------------------------------------------------------------------ static response
    def _midspan_flexibility(self) -> np.ndarray:
        """g = K⁻¹ S_mid: by reciprocity the mid-span deflection under a unit force at x is
        S(x) @ g [m/N]."""
        _, K = self._mass_stiffness()
        S = np.zeros(self.n_dof)
        d, w = self.midspan_weights()
        S[d] = w
        return linalg.solve(K, S, assume_a="pos")

    def static_midspan_influence(self, x) -> np.ndarray | float:
        """Mid-span deflection [m/N] for a unit downward static force at ``x`` [m], from the
        FE static solve (consistent nodal loads). Zero off the span (x < 0 or x > span).

        Returns a float for scalar x, else an array of x's shape.
        """
        g = self._midspan_flexibility()
        xa = np.asarray(x, dtype=float)
        out = np.zeros(xa.shape)
        for k, xv in np.ndenumerate(xa):
            if 0.0 <= xv <= self.span:
                dofs, w = self.shape_functions(xv)
                out[k] = w @ g[dofs]
        return float(out) if out.ndim == 0 else out

    def static_midspan_max(self, axle_positions, axle_forces) -> float:
        """Maximum static mid-span deflection [m] over all positions of an axle group.

        docs/model.md §5.5: the denominator of the impact factor is the largest static mid-span
        deflection over every static position of the same vehicle, not the deflection at
        the symmetric position. The group (positions relative to the leading axle [m],
        forces [N]) is placed with its leading axle at s for every s from 0 (entering) until
        the last axle leaves; axles off the span carry nothing. The maximum is taken over a
        grid of 2001 values of s, every s putting an axle on a node (mid-span included: the
        kinks of the FE influence line), refined by a bounded scalar search around the four
        best candidates.

        Parameters
        ----------
        axle_positions: axle positions [m] along the vehicle, shape (n_a,) (any origin; the
            foremost is taken as the leading axle). axle_forces: static forces [N], (n_a,).

        Returns
        -------
        Maximum static mid-span deflection [m].
        """
        p = np.atleast_1d(np.asarray(axle_positions, dtype=float))
        F = np.atleast_1d(np.asarray(axle_forces, dtype=float))
        if p.shape != F.shape or p.ndim != 1 or p.size == 0:
            raise ModelError("axle_forces", axle_forces,
                             "one force [N] per axle position, 1-D, same length")
        g = self._midspan_flexibility()
        L = float(self.span)
        lead = p.max()
        rel = p - lead  # leading axle at 0

        def total(s: float) -> float:
            acc = 0.0
            for r, f in zip(rel, F, strict=True):
                x = s + r
                if 0.0 <= x <= L:
                    dofs, w = self.shape_functions(x)
                    acc += f * (w @ g[dofs])
            return acc

        s_end = L - rel.min()
        grid = np.linspace(0.0, s_end, 2001)
        nodes = self.node_positions()
        kinks = (nodes[None, :] - rel[:, None]).ravel()
        cand = np.unique(np.concatenate([grid, kinks[(kinks >= 0) & (kinks <= s_end)]]))
        vals = np.array([total(s) for s in cand])
        best = float(vals.max())
        for i in np.argsort(vals)[::-1][:4]:
            lo, hi = cand[max(i - 1, 0)], cand[min(i + 1, cand.size - 1)]
            if hi > lo:
                res = optimize.minimize_scalar(lambda s: -total(s), bounds=(lo, hi),
                                               method="bounded",
                                               options={"xatol": 1e-10 * L})
                best = max(best, -float(res.fun))
        return best

    def static_midspan_moment_max(self, axle_positions, axle_forces) -> float:
        """Maximum static mid-span bending moment [N m] (sagging positive) over all positions
        of the axle group crossing the span, from the exact influence line of a simply
        supported beam, ``m(x) = min(x, L − x) / 2`` per newton: piecewise linear, so the
        maximum is at a position where some axle is at 0, L/2 or L (all are tried).

        Parameters: as :meth:`static_midspan_max`.
        """
        p = np.atleast_1d(np.asarray(axle_positions, dtype=float))
        F = np.atleast_1d(np.asarray(axle_forces, dtype=float))
        if p.shape != F.shape or p.ndim != 1 or p.size == 0:
            raise ModelError("axle_forces", axle_forces,
                             "one force [N] per axle position, 1-D, same length")
        L = float(self.span)
        rel = p - p.max()
        cand = (np.array([0.0, 0.5 * L, L])[None, :] - rel[:, None]).ravel()
        x = cand[:, None] + rel[None, :]
        m = np.where((x >= 0.0) & (x <= L), 0.5 * np.minimum(x, L - x), 0.0)
        return float(np.max(m @ F))

    # ------------------------------------------------------------------ validation only
    def moving_force_response(self, axle_positions, axle_forces, speed: float, dt: float,
                              *, duration: float | None = None) -> MovingForceResponse:
        """Response to constant forces moving at ``speed`` — a validation integrator.

        Newmark average acceleration (β = 1/4, γ = 1/2: unconditionally stable, no
        numerical damping; period elongation ≈ (ω dt)²/12) on :meth:`fe_matrices`, from
        rest, the force vector at each time assembled from :meth:`shape_functions` at every
        axle on the span (axles off the span load nothing; no self-weight, as in thesis
        §7.2.1). Not the production kernel.

        Parameters
        ----------
        axle_positions: positions relative to the leading axle [m] (leading 0, others
            negative), shape (n_a,). axle_forces: constant downward forces [N], (n_a,).
        speed: v [m/s] > 0. dt: time step [s] > 0.
        duration: simulated time [s]; default: until the last axle leaves plus two
            fundamental periods of free vibration.

        Returns
        -------
        :class:`MovingForceResponse`; t = 0 when the leading axle enters at x = 0.
        """
        v = check_positive("speed", speed, "m/s")
        h = check_positive("dt", dt, "s")
        p = np.atleast_1d(np.asarray(axle_positions, dtype=float))
        F = np.atleast_1d(np.asarray(axle_forces, dtype=float))
        if p.shape != F.shape or p.ndim != 1 or p.size == 0:
            raise ModelError("axle_forces", axle_forces,
                             "one force [N] per axle position, 1-D, same length")
        rel = p - p.max()
        L = float(self.span)
        if duration is None:
            duration = (L - rel.min()) / v + 2.0 / self.natural_frequencies(1)[0]
        n_steps = int(np.ceil(check_positive("duration", duration, "s") / h))
        t = h * np.arange(n_steps + 1)
        M, C, K = self.fe_matrices()
        n = self.n_dof
        # force history (n_steps+1, n): consistent loads of every axle on the span
        Fh = np.zeros((t.size, n))
        for r, f in zip(rel, F, strict=True):
            x = v * t + r
            on = np.flatnonzero((x >= 0.0) & (x <= L))
            for k in on:
                dofs, w = self.shape_functions(x[k])
                Fh[k, dofs] += f * w
        beta, gamma = 0.25, 0.5
        c0 = 1.0 / (beta * h * h)
        c1 = gamma / (beta * h)
        c2 = 1.0 / (beta * h)
        c3 = 1.0 / (2 * beta) - 1.0
        c4 = gamma / beta - 1.0
        c5 = h * (gamma / (2 * beta) - 1.0)
        Keff = linalg.cho_factor(K + c0 * M + c1 * C)
        u = np.zeros(n)
        vel = np.zeros(n)
        acc = linalg.solve(M, Fh[0] - C @ vel - K @ u, assume_a="pos")
        U = np.zeros((t.size, n))
        for k in range(1, t.size):
            rhs = (Fh[k] + M @ (c0 * u + c2 * vel + c3 * acc)
                   + C @ (c1 * u + c4 * vel + c5 * acc))
            u_new = linalg.cho_solve(Keff, rhs)
            acc_new = c0 * (u_new - u) - c2 * vel - c3 * acc
            vel = vel + h * ((1 - gamma) * acc + gamma * acc_new)
            u, acc = u_new, acc_new
            U[k] = u
        dw, ww = self.midspan_weights()
        dm, wm = self.midspan_moment_weights()
        return MovingForceResponse(t, U[:, dw] @ ww, U[:, dm] @ wm)

    # ------------------------------------------------------------------ runs on the mesh
    def n_dof_estimate(self) -> int:
        """2 per element, and with the track on the bridge about 5 per bay of rail (rail
        ``w, θ`` at two nodes, a sleeper) over the span and both approaches."""
        rail = 0
        if self.with_track:
            rail = int(5 * (float(self.span) + 2 * float(self.approach)) / float(self.bay))
        return 2 * int(self.elements) + rail

    def check_run(self, mesh, wheel_x: np.ndarray, x_lead0: float, warmup: float,
                  distance: float) -> None:
        """With the track on the bridge the wheels stay on the rail: its free ends over
        rigid ground are a step of the loaded rail's deflection (a wheel rolling off one
        meets a 1-2 mm wall)."""
        if not self.with_track:
            return
        rear = float(np.min(wheel_x))
        if x_lead0 + rear < mesh.x_start:
            raise ModelError("run.warmup", warmup,
                             f"<= {-mesh.x_start + rear:.4g} m with the track on the "
                             f"bridge (the rear wheel starts on the rail, which begins "
                             f"{-mesh.x_start:g} m before the deck; lengthen track.approach)")
        if x_lead0 + distance > mesh.x_start + mesh.length:
            raise ModelError("run.distance", distance,
                             f"<= {mesh.x_start + mesh.length - x_lead0:.4g} m with the track "
                             "on the bridge (the leading wheel must stay on the rail; "
                             "lengthen track.approach)")

    def static_reference(self, mesh, wheel_x: np.ndarray, loads: np.ndarray
                         ) -> tuple[float, float]:
        """The maximum static mid-span deflection [m] and moment [N m] of the axle loads
        ``loads`` [N] at ``wheel_x`` [m] over all positions: of this beam, or with the
        track on the bridge of the same rail-sleeper-bridge mesh (the rail spreads the
        load)."""
        if self.with_track:
            from .track_on_bridge import static_probe_max

            return (static_probe_max(mesh, 0, wheel_x, loads),
                    static_probe_max(mesh, 1, wheel_x, loads))
        return (self.static_midspan_max(wheel_x, loads),
                self.static_midspan_moment_max(wheel_x, loads))
