"""A track on a mesh fixed in space, as the track describes itself to the engine.

``fe-discrete`` and ``bridge`` build a :class:`FixedMesh` (consistent mass, stiffness and
damping, own weight, element DOFs and shape functions, support elements, probes); the engine
(:mod:`taichi_rail.fixed_mesh_model`, the kernels) couples it with the vehicle. Shape functions are
polynomials in the element coordinate ``ξ`` in ``[0, 1]`` (:func:`hermite_coefficients`,
:func:`polynomial_coefficients`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from ..band_storage import bandwidth
from ..supports import support_element_forces


@dataclass(frozen=True)
class FixedMesh:
    """A fixed-mesh track as the integrators see it (all SI).

    Attributes
    ----------
    M, K, C: consistent mass, linear stiffness and damping (n_t, n_t) without the support
        elements; symmetric, banded with half-bandwidth ``band``.
    gravity: own-weight load [N, N m], (n_t,).
    x_start: track coordinate of the mesh's first node [m]. element_length: l [m] (uniform).
    element_dofs: the element DOFs ``(w1, θ1, w2, θ2)`` (n_e, 4), -1 where constrained.
    shape_coeffs: (4, 4): ``N_k(ξ) = Σ_p shape_coeffs[k, p] ξ^p`` [-, m], ``ξ`` in [0, 1].
    moment_coeffs: (4, 2): sagging moment ``M(ξ) = Σ_k (a_k + b_k ξ) u_k`` [N m per DOF].
    support_dofs: (n_s, 2) int, rail ``w`` DOF and sleeper DOF of each support.
    support_constants: ``(k_pad, c_pad, k_ballast, c_ballast)`` [N/m, N s/m, N/m, N s/m].
    lift_off: pad and ballast carry no tension.
    record_sleepers: ``(first, stop)`` range of supports whose forces are recorded.
    probes: ``(name, dofs, weights)`` linear functionals of the track state whose max is
        recorded (e.g. the bridge's mid-span deflection [m] and moment [N m]).
    length: mesh length [m] (the wheels are on it for ``0 <= x - x_start < length``).
    window_bay, window_dofs: a moving window (0: none): every time the vehicle has advanced
        ``window_bay`` [m] the state moves ``window_dofs`` DOFs towards the start (one bay;
        the DOFs at the far end restart from :meth:`rest_state`, at rest) and the wheels'
        mesh coordinates go back by ``window_bay`` (:func:`window_count`).
    flexibility_coeffs: ``None``, or the interior flexibility of the loaded element
        ``g(ξ) = Σ_p flexibility_coeffs[p] ξ^p`` [m/N] (:data:`FLEXIBILITY_DEGREE` + 1,)
        (the same for every element), in series with each wheel's Hertz contact
        (docs/model.md §5.4, "interior flexibility"; :meth:`flexibility_at`).
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    gravity: np.ndarray
    x_start: float
    element_length: float
    element_dofs: np.ndarray
    shape_coeffs: np.ndarray
    moment_coeffs: np.ndarray
    support_dofs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    support_constants: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    lift_off: bool = False
    record_sleepers: tuple[int, int] = (0, 0)
    probes: tuple[tuple[str, np.ndarray, np.ndarray], ...] = ()
    window_bay: float = 0.0
    window_dofs: int = 0
    flexibility_coeffs: np.ndarray | None = None

    @property
    def n_t(self) -> int:
        """Track DOFs."""
        return self.M.shape[0]

    @property
    def n_e(self) -> int:
        """Elements."""
        return self.element_dofs.shape[0]

    @property
    def n_s(self) -> int:
        """Support elements (sleepers)."""
        return self.support_dofs.shape[0]

    @property
    def length(self) -> float:
        """Mesh length [m]."""
        return self.n_e * self.element_length

    @cached_property
    def rest_state(self) -> np.ndarray:
        """The track at rest under its own weight, all supports active, (n_t,) [m, rad]."""
        return np.linalg.solve(self.support_stiffness(np.ones(self.n_s)), self.gravity)

    def shift(self, u: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        """Advance a moving window by one bay in place on track states (R, n_t) (numpy path
        of the kernel's shift)."""
        d = self.window_dofs
        for arr, rest in ((u, self.rest_state), (v, 0.0), (a, 0.0)):
            arr[:, :-d] = arr[:, d:].copy()
            arr[:, -d:] = rest[-d:] if isinstance(rest, np.ndarray) else rest

    @cached_property
    def mass_inverse(self) -> np.ndarray:
        """``M⁻¹`` (n_t, n_t), dense (numpy reference path only)."""
        return np.linalg.inv(self.M)

    @property
    def band(self) -> int:
        """Half-bandwidth of M, K, C and of the support elements."""
        b = bandwidth(self.M, self.K, self.C)
        if self.n_s:
            b = max(b, int(np.max(np.abs(self.support_dofs[:, 0] - self.support_dofs[:, 1]))))
        return b

    def cholesky_band(self) -> np.ndarray:
        """The banded Cholesky factor ``M = L Lᵀ`` in the kernel's storage (n_t, 2p + 1):
        column ``q < p``: ``L[i, i - p + q]`` (0 outside); column ``p``: ``1 / L[i, i]``;
        column ``p + q`` (q = 1..p): ``L[i + q, i]`` (0 outside)."""
        p, n = self.band, self.n_t
        ab = np.zeros((p + 1, n))  # lower form for cholesky_banded
        for d in range(p + 1):
            ab[d, :n - d] = np.diagonal(self.M, offset=-d)
        Lb = scipy.linalg.cholesky_banded(ab, lower=True)  # Lb[d, i] = L[i + d, i]
        out = np.zeros((n, 2 * p + 1))
        for q in range(p):
            d = p - q
            out[d:, q] = Lb[d, :n - d]
        out[:, p] = 1.0 / Lb[0]
        for q in range(1, p + 1):
            out[:n - q, p + q] = Lb[q, :n - q]
        return out

    def weights_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Element DOFs (…, 4) (clamped to 0 where unused), shape-function weights (…, 4) and
        moment weights (…, 4) at track coordinates ``x`` [m] (zero weights off the mesh and
        on constrained DOFs)."""
        x = np.asarray(x, dtype=float)
        s = (x - self.x_start) / self.element_length
        e = np.floor(s).astype(np.int64)
        on = (e >= 0) & (e < self.n_e)
        ec = np.clip(e, 0, self.n_e - 1)
        xi = np.where(on, s - ec, 0.0)
        powers = xi[..., None] ** np.arange(4)
        N = np.einsum("...p,kp->...k", powers, self.shape_coeffs)
        Mw = self.moment_coeffs[:, 0] + xi[..., None] * self.moment_coeffs[:, 1]
        dofs = self.element_dofs[ec]
        use = on[..., None] & (dofs >= 0)
        return (np.where(use, dofs, 0), np.where(use, N, 0.0), np.where(use, Mw, 0.0))

    def flexibility_at(self, x: np.ndarray) -> np.ndarray:
        """The interior flexibility ``g`` [m/N] at track coordinates ``x`` [m] (same shape;
        0 off the mesh and without :attr:`flexibility_coeffs`), by Horner's rule in the
        element coordinate ``ξ`` (the kernel's order of operations)."""
        x = np.asarray(x, dtype=float)
        if self.flexibility_coeffs is None:
            return np.zeros(x.shape)
        s = (x - self.x_start) / self.element_length
        e = np.floor(s)
        on = (e >= 0) & (e < self.n_e)
        xi = s - e
        c = self.flexibility_coeffs
        g = np.full(x.shape, c[-1])
        for q in range(c.size - 2, -1, -1):
            g = c[q] + xi * g
        return np.where(on, g, 0.0)

    def support_forces(self, u: np.ndarray, v: np.ndarray, scale: np.ndarray,
                       pad_scale: np.ndarray | float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Compressive pad and ballast forces (R, n_s) [N] for track states (R, n_t),
        ballast factors (R, n_s) and pad factors (R, n_s) or 1.0 (each on the element's
        stiffness and damping); no tension with ``lift_off``, except in the pad of a hung
        sleeper (factor 0), from which the sleeper hangs
        (:func:`~taichi_rail.supports.support_element_forces`)."""
        r, z = self.support_dofs[:, 0], self.support_dofs[:, 1]
        return support_element_forces(u[:, r] - u[:, z], v[:, r] - v[:, z], u[:, z], v[:, z],
                                      *self.support_constants, pad_scale, scale, self.lift_off)

    def support_stiffness(self, scale: np.ndarray, pad_on: np.ndarray | None = None,
                          ballast_on: np.ndarray | None = None,
                          pad_scale: np.ndarray | None = None) -> np.ndarray:
        """``K`` plus the support springs (n_t, n_t) for ballast factors ``scale`` (n_s,),
        pad factors ``pad_scale`` (n_s,) (default ones) and the active elements (default
        all)."""
        kp, _, kb, _ = self.support_constants
        ps = np.ones(self.n_s) if pad_on is None else pad_on.astype(float)
        if pad_scale is not None:
            ps = ps * pad_scale
        bs = scale * (1.0 if ballast_on is None else ballast_on.astype(float))
        K = self._with_supports(self.K, kp * ps, kb * bs)
        z = self.support_dofs[:, 1]
        free = z[(ps == 0) & (bs == 0)]  # a sleeper held by nothing: hold it at 0
        K[free, :] = 0.0
        K[:, free] = 0.0
        K[free, free] = 1.0
        return K

    def support_damping(self) -> np.ndarray:
        """``C`` plus the dampers of every support element (n_t, n_t) [N s/m]."""
        _, cp, _, cb = self.support_constants
        return self._with_supports(self.C, np.full(self.n_s, cp), np.full(self.n_s, cb))

    def _with_supports(self, base: np.ndarray, pad: np.ndarray, ballast: np.ndarray
                       ) -> np.ndarray:
        """``base`` (n_t, n_t) plus the pad (rail-sleeper) and ballast (sleeper-ground)
        coefficients (n_s,) each, as springs or dampers."""
        A = base.copy()
        r, z = self.support_dofs[:, 0], self.support_dofs[:, 1]
        np.add.at(A, (r, r), pad)
        np.add.at(A, (z, z), pad + ballast)
        np.add.at(A, (r, z), -pad)
        np.add.at(A, (z, r), -pad)
        return A


FLEXIBILITY_DEGREE = 6
"""Degree in ``ξ`` of an element's interior flexibility: the Euler element's
``l³ ξ³ (1 - ξ)³ / (3 EI)`` and the Timoshenko element's (bending and shear) are both
polynomials of degree 6 (:attr:`FixedMesh.flexibility_coeffs`)."""


def flexibility_coefficients(values_at: callable) -> np.ndarray:
    """Coefficients (:data:`FLEXIBILITY_DEGREE` + 1,) [m/N] of an element's interior
    flexibility ``values_at(ξ) -> (len(ξ),)`` [m/N], 0 at both nodes, by least squares at
    25 Chebyshev points of ``(0, 1)`` and exact zeros at ``ξ = 0, 1`` (the fit of the
    Timoshenko element's ``g`` is exact to 1e-13 of its maximum)."""
    k = np.arange(25)
    xi = 0.5 - 0.5 * np.cos(np.pi * (k + 0.5) / k.size)
    V = xi[:, None] ** np.arange(FLEXIBILITY_DEGREE + 1)
    # g(0) = 0 and g(1) = 0: no constant term, and the coefficients sum to 0 (eliminate
    # the last): g = Σ_{p=1..5} c_p (ξ^p - ξ^6)
    B = V[:, 1:-1] - V[:, -1:]
    c = np.linalg.lstsq(B, np.asarray(values_at(xi), dtype=float), rcond=None)[0]
    return np.concatenate([[0.0], c, [-np.sum(c)]])


def euler_flexibility_coefficients(EI: float, h: float) -> np.ndarray:
    """The Euler beam element's interior flexibility ``h³ ξ³ (1 - ξ)³ / (3 EI)`` [m/N]
    (clamped at both nodes, ``a = ξ h``, ``b = h - a``: ``a³ b³ / (3 EI h³)``) as
    coefficients (7,) in ``ξ``, for bending stiffness ``EI`` [N m²] and length ``h`` [m]."""
    return h**3 / (3.0 * EI) * np.array([0.0, 0.0, 0.0, 1.0, -3.0, 3.0, -1.0])


def hermite_coefficients(h: float) -> np.ndarray:
    """Cubic Hermite shape functions as polynomial coefficients (4, 4) in ``ξ`` (element
    length ``h`` [m]): ``N1 = 1 - 3ξ² + 2ξ³``, ``N2 = h(ξ - 2ξ² + ξ³)``, ``N3 = 3ξ² - 2ξ³``,
    ``N4 = h(ξ³ - ξ²)``."""
    return np.array([[1.0, 0.0, -3.0, 2.0], [0.0, h, -2.0 * h, h], [0.0, 0.0, 3.0, -2.0],
                     [0.0, 0.0, -h, h]])


def polynomial_coefficients(values_at: callable, degree: int) -> np.ndarray:
    """Coefficients (4, degree + 1) of the 4 functions ``values_at(ξ) -> (len(ξ), 4)``,
    polynomials of ``degree`` in ``ξ``, from an exact fit at equispaced points."""
    xi = np.linspace(0.0, 1.0, degree + 1)
    V = xi[:, None] ** np.arange(degree + 1)
    return np.linalg.solve(V, values_at(xi)).T


def hermite_element(EI: float, mu: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Consistent mass [kg, kg m, kg m²] and stiffness [N/m, N, N m] (4, 4) of a cubic
    Hermite Euler beam element (w1, θ1, w2, θ2) of bending stiffness ``EI`` [N m²], mass
    ``mu`` [kg/m] and length ``h`` [m]."""
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    m = mu * h / 420.0 * np.array([[156, 22 * h, 54, -13 * h],
                                   [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                   [54, 13 * h, 156, -22 * h],
                                   [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    return m, k
