"""Finite-element rail on discrete pads, sleepers and ballast (thesis Ch. 6, docs/model.md §5.4).

The rail is a chain of plane Timoshenko beam elements (4 DOFs each: ``w, θ`` at both nodes,
eq 6.1) with free ends. Under every sleeper a pad (``k_pad``, ``c_pad``) joins the rail node
above the sleeper to the sleeper mass ``m_sleeper``; a ballast spring-damper (``k_ballast``,
``c_ballast``) joins the sleeper to rigid ground. The mesh is fixed in space: the vehicle moves
over it, so this track has no co-moving matrices (:meth:`TrackModel.matrices` is not
implemented); the time-domain kernel uses :meth:`FEDiscreteTrack.assemble` and
:meth:`FEDiscreteTrack.contact_weights` at the current wheel positions.

Conventions and choices (written down where the thesis is silent or wrong):

* Downward displacements positive (docs/model.md §1). ``θ`` is the rotation of the cross-section,
  ``θ = dw/dx − γ`` (``γ`` the shear strain), so that ``θ = dw/dx`` in the Euler-Bernoulli
  limit; with this convention eq 6.2 holds as printed for downward ``w``.
* Element: the *interdependent interpolation* Timoshenko element (Przemieniecki 1968;
  Friedman & Kosmatka 1993), ``Φ = 12 E I / (κ G A l²)`` (eq 6.3, ``κ`` = ``shear_coefficient``,
  the thesis's ``T_r``). Its stiffness is eq 6.2 exactly. Its displacement shape functions
  solve the homogeneous static Timoshenko equations, so for loads applied at nodes the
  static nodal solution is exact whatever the mesh.
* Consistent mass with rotary inertia: ``m = ∫ μ N_wᵀ N_w dx + ∫ ρ I N_θᵀ N_θ dx`` with the
  same (Φ-dependent) shape functions as the stiffness, integrated exactly by 4-point
  Gauss-Legendre quadrature. At ``Φ = 0`` it is eq 6.4, **with one erratum**: eq 6.4 prints
  ``-12`` at entries (1, 3) and (3, 1) of the rotary-inertia matrix; the integral gives
  ``-36`` (the printed matrix would give a rigid translation rotary inertia, row sums
  ``24 ρI/30l ≠ 0``). The thesis's own matrix is the ``Φ → 0`` limit of ours, i.e. eq 6.4 takes
  the Euler-Bernoulli (Hermite) interpolation for the mass, with the rotary inertia acting
  on the slope ``dw/dx`` instead of the section rotation: it does not converge to a
  Timoshenko rail. ``mass_model = "timoshenko"`` (default) keeps the mass consistent with the
  stiffness; ``"eq-6.4"`` reproduces the thesis (corrected). Measured on the default track,
  mid-bay point receptance: equal at 100 Hz (2e-4), 1.3 % apart at 500 Hz, 11 % at 1.5 kHz;
  pinned-pinned resonance 1016 Hz ("timoshenko") vs 972 Hz ("eq-6.4") with 2 elements per
  bay, 978 vs 950 Hz with 8 (converged "timoshenko": 977 Hz).
* Mass per length: the translational mass uses ``mu`` (56 kg/m, Table 6.1); ``rho`` only
  enters the rotary inertia ``ρ I``. Table 6.1 is self-consistent: ``ρ A`` = 7810 × 7.17e-3 =
  55.998 kg/m, 0.004 % below ``μ``.
* Sleepers sit at every ``bay`` starting ``bay / 2`` from the left end, so both rail ends are
  mid-bay (``length / bay`` sleepers; the default 42 m track has 70). Each sleeper coincides
  with a rail node (thesis §6.2.1 assumption 4). Between sleepers there are
  ``elements_per_bay`` equal elements; each ``bay / 2`` overhang has ``ceil(epb / 2)`` equal
  elements, so an even ``elements_per_bay`` gives a uniform mesh of ``bay / epb`` (default 4:
  0.15 m elements; the thesis's is 2).
* DOF order runs along the track: ``w_j, θ_j`` of rail node ``j``, followed by the sleeper
  DOF when node ``j`` is above a sleeper. This keeps the matrices banded: half-bandwidth 4
  (rail alone: 3); see :attr:`FEAssembly.half_bandwidth` and :meth:`FEAssembly.banded`.
  Matrices are returned dense (numpy, ``(n, n)``); 632 DOFs for the default track (352 with
  the thesis's 2 elements per bay).
* Between nodes the rail deflection under a point force comes from the shape functions
  (docs/model.md §5.4), which miss the force's own in-element deflection (mostly the shear kink,
  ≤ ``P l / 4κGA``: 38 µm, 3.5 % of the static deflection, under 100 kN mid-element with
  0.3 m elements; O(l)). :meth:`FEDiscreteTrack.local_flexibility` gives the exact static
  correction. By default (``interior_flexibility = True``; the thesis has none) it is a
  massless compliance in series with each wheel's Hertz spring everywhere the contact
  is evaluated (the kernels, the numpy reference, the static state, the bay receptances and
  the periodic sleeper passing; docs/model.md §5.4).
* Rail bending moment is sagging-positive (tension in the rail foot, like the Hetényi
  ``M`` of docs/model.md §10): ``M = −E I dθ/dx``.
* Lift-off (``lift_off = True``, thesis §6.2.2, Dong et al. 1994): a pad carries force only
  while its compression ``Δ_p = w_rail − z_sleeper > 0`` and a ballast element only while
  ``Δ_b = z_sleeper > 0`` (both from the unstressed state); the force is then
  ``max(k Δ + c dΔ/dt, 0)``, else 0, i.e. pad and ballast forces are clipped at zero tension
  (:meth:`FEDiscreteTrack.support_forces`), except the pad of a hung sleeper (ballast
  factor 0), from which the sleeper hangs (thesis §6.4.1: the fastening takes the
  tension). The time-domain kernel evaluates this every step; the matrices of
  :meth:`FEDiscreteTrack.assemble` are the linear (all in contact)
  ones. :meth:`FEDiscreteTrack.static_response` solves the static lift-off problem by an
  active-set iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from ..defects import check_joint_start
from ..errors import ModelError, check_positive
from ..support_field import SupportVariability
from ..supports import lift_off_active_set, support_element_forces
from ..vehicles import GRAVITY
from .base import DefectSites, TrackModel, parameter
from .fixed_mesh_description import FixedMesh, flexibility_coefficients, polynomial_coefficients

THESIS_MESH: dict[str, object] = {"elements_per_bay": 2, "interior_flexibility": False}
"""The thesis's mesh (Ch. 6: two elements of half a bay, nothing between the nodes), as
track keys: ``FEDiscreteTrack(**THESIS_MESH)`` reproduces its figures; the default mesh is
converged instead (docs/model.md §5.4)."""

MASS_MODELS = ("timoshenko", "eq-6.4")
"""Rail element mass matrices: Φ-dependent consistent (default) or the thesis's eq 6.4."""

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)  # on [0, 1]
_GAUSS_W = 0.5 * _GAUSS_W


def timoshenko_shape_functions(xi: np.ndarray, length: float, phi: float
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interdependent-interpolation Timoshenko shape functions and their x-derivatives.

    Parameters
    ----------
    xi:
        Local coordinate ``s / l`` in [0, 1], any shape ``(...)``.
    length:
        Element length ``l`` [m].
    phi:
        ``Φ = 12 E I / (κ G A l²)`` [-]; ``Φ = 0`` gives the Euler-Bernoulli (Hermite) element.

    Returns
    -------
    N_w, dN_w, N_theta, dN_theta:
        Each ``(..., 4)`` over the DOFs ``(w1, θ1, w2, θ2)``: displacement ``w = N_w · q``
        [m], its slope ``dw/dx = dN_w · q``, section rotation ``θ = N_theta · q`` [rad] and
        curvature ``dθ/dx = dN_theta · q`` [1/m].
    """
    x = np.asarray(xi, dtype=float)[..., None]
    L, p = float(length), float(phi)
    a = 1.0 / (1.0 + p)
    x2, x3 = x * x, x * x * x
    Nw = a * np.concatenate([
        1.0 + p - p * x - 3.0 * x2 + 2.0 * x3,
        L * ((1.0 + p / 2) * x - (2.0 + p / 2) * x2 + x3),
        p * x + 3.0 * x2 - 2.0 * x3,
        L * (-(p / 2) * x - (1.0 - p / 2) * x2 + x3),
    ], axis=-1)
    dNw = a * np.concatenate([
        (-p - 6.0 * x + 6.0 * x2) / L,
        (1.0 + p / 2) - (4.0 + p) * x + 3.0 * x2,
        (p + 6.0 * x - 6.0 * x2) / L,
        -(p / 2) - (2.0 - p) * x + 3.0 * x2,
    ], axis=-1)
    Nt = a * np.concatenate([
        6.0 * (x2 - x) / L,
        1.0 + p - (4.0 + p) * x + 3.0 * x2,
        -6.0 * (x2 - x) / L,
        -(2.0 - p) * x + 3.0 * x2,
    ], axis=-1)
    dNt = a * np.concatenate([
        6.0 * (2.0 * x - 1.0) / L**2,
        (6.0 * x - (4.0 + p)) / L,
        -6.0 * (2.0 * x - 1.0) / L**2,
        (6.0 * x - (2.0 - p)) / L,
    ], axis=-1)
    return Nw, dNw, Nt, dNt


def timoshenko_stiffness(EI: float, length: float, phi: float) -> np.ndarray:
    """Timoshenko element stiffness, eq 6.2 [N/m, N, N m], (4, 4) over ``(w1, θ1, w2, θ2)``."""
    L, p = float(length), float(phi)
    k = np.array([
        [12.0, 6.0 * L, -12.0, 6.0 * L],
        [6.0 * L, L**2 * (4.0 + p), -6.0 * L, L**2 * (2.0 - p)],
        [-12.0, -6.0 * L, 12.0, -6.0 * L],
        [6.0 * L, L**2 * (2.0 - p), -6.0 * L, L**2 * (4.0 + p)],
    ])
    return EI / (L**3 * (1.0 + p)) * k


def timoshenko_mass(mu: float, rho_I: float, length: float, phi: float) -> np.ndarray:
    """Consistent Timoshenko element mass with rotary inertia [kg, kg m, kg m²], (4, 4).

    ``∫ μ N_wᵀ N_w + ρI N_θᵀ N_θ dx`` over the element with the shape functions of
    :func:`timoshenko_shape_functions` (exact: the integrand is a polynomial of degree 6).

    Parameters
    ----------
    mu: translational mass per length [kg/m]. rho_I: rotary inertia per length ρI [kg m].
    length: element length [m]. phi: shear parameter Φ [-].
    """
    Nw, _, Nt, _ = timoshenko_shape_functions(_GAUSS_X, length, phi)
    w = _GAUSS_W[:, None, None] * length
    return (mu * np.sum(w * Nw[:, :, None] * Nw[:, None, :], axis=0)
            + rho_I * np.sum(w * Nt[:, :, None] * Nt[:, None, :], axis=0))


@dataclass(frozen=True)
class FEAssembly:
    """Global matrices and DOF maps of an :class:`FEDiscreteTrack`.

    Attributes
    ----------
    M, C, K:
        Mass [kg], damping [N s/m] and stiffness [N/m] matrices, dense ``(n, n)``, symmetric
        and banded with half-bandwidth :attr:`half_bandwidth` (rotational rows in kg m, N m…).
    w_dofs, theta_dofs:
        Rail vertical and rotation DOF of every rail node, ``(n_nodes,)`` int.
    sleeper_dofs:
        Sleeper vertical DOF of every sleeper, ``(n_sleepers,)`` int.
    sleeper_nodes:
        Rail node above every sleeper, ``(n_sleepers,)`` int.
    node_x, sleeper_x:
        Positions from the left rail end [m], ``(n_nodes,)`` and ``(n_sleepers,)``.
    ballast_scale, pad_scale:
        Support factors used for the ballast and pad elements, ``(n_sleepers,)``.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    w_dofs: np.ndarray
    theta_dofs: np.ndarray
    sleeper_dofs: np.ndarray
    sleeper_nodes: np.ndarray
    node_x: np.ndarray
    sleeper_x: np.ndarray
    ballast_scale: np.ndarray
    pad_scale: np.ndarray

    @property
    def n_dof(self) -> int:
        """Number of DOFs ``n`` (2 per rail node + 1 per sleeper)."""
        return self.M.shape[0]

    @cached_property
    def half_bandwidth(self) -> int:
        """Largest ``|i − j|`` with a nonzero ``M``, ``C`` or ``K`` entry."""
        nz = (self.M != 0) | (self.C != 0) | (self.K != 0)
        i, j = np.nonzero(nz)
        return int(np.max(np.abs(i - j))) if i.size else 0

    @property
    def dof_labels(self) -> tuple[str, ...]:
        """A label per DOF, e.g. ``rail.w[3]``, ``rail.theta[3]``, ``sleeper.z[1]``."""
        labels = [""] * self.n_dof
        for j, (a, b) in enumerate(zip(self.w_dofs, self.theta_dofs, strict=True)):
            labels[a], labels[b] = f"rail.w[{j}]", f"rail.theta[{j}]"
        for s, d in enumerate(self.sleeper_dofs):
            labels[d] = f"sleeper.z[{s}]"
        return tuple(labels)

    @property
    def rigid_translation(self) -> np.ndarray:
        """Unit downward translation of rail and sleepers (θ = 0), ``(n,)``."""
        r = np.zeros(self.n_dof)
        r[self.w_dofs] = 1.0
        r[self.sleeper_dofs] = 1.0
        return r

    def banded(self, which: str = "K") -> np.ndarray:
        """``M``, ``C`` or ``K`` in LAPACK band storage for ``scipy.linalg.solve_banded``.

        Returns
        -------
        ab: ``(2 p + 1, n)`` with ``p`` = :attr:`half_bandwidth`; ``ab[p + i − j, j] = A[i, j]``.
        """
        if which not in ("M", "C", "K"):
            raise ModelError("which", which, "one of 'M', 'C', 'K'")
        A = getattr(self, which)
        p, n = self.half_bandwidth, self.n_dof
        ab = np.zeros((2 * p + 1, n))
        for d in range(-p, p + 1):
            diag = np.diagonal(A, offset=d)
            if d >= 0:
                ab[p - d, d:] = diag
            else:
                ab[p - d, :n + d] = diag
        return ab


@dataclass(frozen=True)
class StaticResponse:
    """Static solution of an :class:`FEDiscreteTrack` (``K u = f``).

    Attributes
    ----------
    u: all DOFs [m, rad], ``(n,)``. rail_deflection: rail ``w`` at every node [m],
    ``(n_nodes,)``. deflection_at_loads: rail ``w`` under each load [m], ``(n_loads,)``
    (with ``interior_flexibility`` the shape functions' plus the load's own in-element
    deflection ``local_flexibility(x) · P``, exact in statics; else the shape functions').
    moment_at_loads: sagging rail bending moment under each load [N m], ``(n_loads,)``.
    pad_forces, ballast_forces: compressive element forces per sleeper [N], ``(n_sleepers,)``.
    assembly: the matrices and maps used (with lift-off: the final active set).
    """

    u: np.ndarray
    rail_deflection: np.ndarray
    deflection_at_loads: np.ndarray
    moment_at_loads: np.ndarray
    pad_forces: np.ndarray
    ballast_forces: np.ndarray
    assembly: FEAssembly


@dataclass(frozen=True)
class _Layout:
    node_x: np.ndarray
    sleeper_x: np.ndarray
    sleeper_nodes: np.ndarray
    w_dofs: np.ndarray
    theta_dofs: np.ndarray
    sleeper_dofs: np.ndarray
    n_dof: int


@dataclass(frozen=True)
class FEDiscreteTrack(TrackModel):
    """Timoshenko rail on discrete pads, sleepers and ballast (thesis Ch. 6, Table 6.1).

    Attributes
    ----------
    k_pad: pad stiffness [N/m]. c_pad: pad damping [N s/m]. m_sleeper: sleeper mass (half
    sleeper, one rail) [kg]. k_ballast: ballast stiffness per sleeper [N/m]. c_ballast:
    ballast damping per sleeper [N s/m]. bay: sleeper spacing [m]. length: rail length [m],
    a whole number of bays. elements_per_bay: Timoshenko elements per bay (int >= 1).
    lift_off: pads and ballast carry no tension (see the module notes).
    E: Young's modulus [N/m²]. G: shear modulus [N/m²]. area: rail section area [m²].
    I: second moment of area [m⁴]. shear_coefficient: Timoshenko κ [-]. rho: rail density
    [kg/m³] (rotary inertia ρI). mu: rail mass per length [kg/m] (translational mass).
    record_margin: results are recorded only this far from either rail end [m].
    mass_model: ``"timoshenko"`` or ``"eq-6.4"`` (see the module notes).
    moving_window: the mesh follows the vehicle by whole bays.
    interior_flexibility: the static flexibility of the loaded element
    (:meth:`local_flexibility`) in series with each wheel's Hertz contact, in both domains.
    pad_cov, ballast_cov, support_correlation, hung_probability, start_offset: random
    supports, drawn per realisation (:class:`~taichi_rail.support_field.SupportVariability`,
    docs/model.md §6); the defaults give the deterministic track.
    """

    k_pad: float = parameter(2.8e8, "N/m", "rail pad stiffness")
    c_pad: float = parameter(3.0e4, "N s/m", "rail pad damping")
    m_sleeper: float = parameter(250.0, "kg", "sleeper mass per rail")
    k_ballast: float = parameter(4.66e7, "N/m", "ballast stiffness per sleeper")
    c_ballast: float = parameter(4.0e4, "N s/m", "ballast damping per sleeper")
    bay: float = parameter(0.6, "m", "sleeper spacing")
    length: float = parameter(42.0, "m", "rail length (whole number of bays)")
    elements_per_bay: int = parameter(4, "-", "Timoshenko elements per sleeper bay (the "
                                       "thesis mesh: 2)")
    lift_off: bool = parameter(False, "-", "pads and ballast carry no tension")
    E: float = parameter(2.07e11, "N/m^2", "rail Young's modulus")
    G: float = parameter(81.0e9, "N/m^2", "rail shear modulus")
    area: float = parameter(7.17e-3, "m^2", "rail cross-section area")
    I: float = parameter(2.35e-5, "m^4", "rail second moment of area")
    shear_coefficient: float = parameter(0.34, "-", "Timoshenko shear coefficient")
    rho: float = parameter(7810.0, "kg/m^3", "rail density (rotary inertia)")
    mu: float = parameter(56.0, "kg/m", "rail mass per length")
    record_margin: float = parameter(15.0, "m", "no recording closer to a rail end")
    mass_model: str = parameter("timoshenko", "-",
                                "rail element mass: 'timoshenko' (consistent with the "
                                "stiffness) or 'eq-6.4' (thesis, Hermite interpolation)")
    moving_window: bool = parameter(False, "-",
                                    "the mesh follows the vehicle by whole bays (long "
                                    "runs; the vehicle stays mid-window)")
    pad_cov: float = parameter(0.0, "-", "coefficient of variation of the per-sleeper pad "
                               "stiffness (lognormal, mean 1; random supports)")
    ballast_cov: float = parameter(0.0, "-", "coefficient of variation of the per-sleeper "
                                   "ballast stiffness (lognormal, mean 1)")
    support_correlation: float = parameter(1.0, "sleepers", "correlation length of the "
                                           "support fields, exp(-|i - j| / length)")
    hung_probability: float = parameter(0.0, "-", "probability that a sleeper hangs "
                                        "(ballast factor 0), per sleeper and realisation")
    start_offset: float | str = parameter(0.0, "m", "the vehicle's start relative to the "
                                          "sleepers, in [0, bay), or 'uniform'")
    interior_flexibility: bool = parameter(True, "-", "the loaded element's static "
                                           "interior flexibility in series with the Hertz "
                                           "contact (docs/model.md §5.4; the thesis: false)")

    model = "fe-discrete"
    OUTPUTS = ("rail_displacement_max", "pad_force_max", "ballast_force_max",
               "rail_moment_max")
    DEFECTS = ("wheel-flat", "dipped-joint", "hung-sleeper")
    RECEPTANCE = "bay-averaged"
    DEFAULT_INTEGRATOR = "newmark"
    source = ("Hegarty 2007 Ch. 6, eq 6.2-6.4 (rotary-inertia erratum: -36, not -12), "
              "Table 6.1 (CEN 56 E 1 rail)")

    def __post_init__(self) -> None:
        for key, unit, zero in (("k_pad", "N/m", False), ("c_pad", "N s/m", True),
                                ("m_sleeper", "kg", False), ("k_ballast", "N/m", False),
                                ("c_ballast", "N s/m", True), ("bay", "m", False),
                                ("length", "m", False), ("E", "N/m^2", False),
                                ("G", "N/m^2", False), ("area", "m^2", False),
                                ("I", "m^4", False), ("shear_coefficient", "-", False),
                                ("rho", "kg/m^3", False), ("mu", "kg/m", False),
                                ("record_margin", "m", True)):
            check_positive(f"track.{key}", getattr(self, key), unit, allow_zero=zero)
        epb = self.elements_per_bay
        if isinstance(epb, bool) or not isinstance(epb, int) or epb < 1:
            raise ModelError("track.elements_per_bay", epb, "an integer >= 1")
        if self.mass_model not in MASS_MODELS:
            raise ModelError("track.mass_model", self.mass_model, f"one of {list(MASS_MODELS)}")
        if not isinstance(self.lift_off, bool):
            raise ModelError("track.lift_off", self.lift_off, "true or false")
        if not isinstance(self.moving_window, bool):
            raise ModelError("track.moving_window", self.moving_window, "true or false")
        if not isinstance(self.interior_flexibility, bool):
            raise ModelError("track.interior_flexibility", self.interior_flexibility,
                             "true or false")
        n = self.length / self.bay
        if abs(n - round(n)) > 1e-9 * max(n, 1.0) or round(n) < 2:
            raise ModelError("track.length", self.length,
                             f"a whole number (>= 2) of sleeper bays of {self.bay:g} m")
        self.support_variability.check(self.bay)
        if 2.0 * self.record_margin >= self.length:
            raise ModelError("track.record_margin", self.record_margin,
                             f"< half the track length ({0.5 * self.length:g} m)")

    @property
    def support_variability(self) -> SupportVariability:
        """The random-support keys of this track (all defaults: none)."""
        return SupportVariability(self.pad_cov, self.ballast_cov, self.support_correlation,
                                  self.hung_probability, self.start_offset)

    # ------------------------------------------------------------------ geometry
    @property
    def n_sleepers(self) -> int:
        """Number of sleepers (= bays) [-]."""
        return int(round(self.length / self.bay))

    @property
    def element_length(self) -> float:
        """Length of the elements between sleepers ``bay / elements_per_bay`` [m]."""
        return self.bay / self.elements_per_bay

    @property
    def uniform_mesh(self) -> bool:
        """Whether every element has :attr:`element_length` (even ``elements_per_bay``):
        then rail node ``j`` is at ``j · element_length`` and a point ``x`` lies in element
        ``floor(x / element_length)``."""
        return self.elements_per_bay % 2 == 0

    @property
    def EI(self) -> float:
        """Rail bending stiffness E I [N m²]."""
        return self.E * self.I

    @property
    def shear_stiffness(self) -> float:
        """Rail shear stiffness κ G A [N]."""
        return self.shear_coefficient * self.G * self.area

    def phi(self, element_length: float) -> float:
        """Shear parameter ``Φ = 12 E I / (κ G A l²)`` (eq 6.3) of an element of length
        ``element_length`` [m] [-]; 3.29 for the default 0.3 m element."""
        return 12.0 * self.EI / (self.shear_stiffness * element_length**2)

    @property
    def recording_window(self) -> tuple[float, float]:
        """``(record_margin, length − record_margin)`` [m]."""
        return self.record_margin, self.length - self.record_margin

    @cached_property
    def _layout(self) -> _Layout:
        nb, epb, bay = self.n_sleepers, self.elements_per_bay, self.bay
        n_end = math.ceil(epb / 2)
        sleeper_x = bay * (0.5 + np.arange(nb))
        parts = [np.linspace(0.0, 0.5 * bay, n_end + 1)]
        for k in range(nb - 1):
            parts.append(sleeper_x[k] + bay * np.arange(1, epb + 1) / epb)
        parts.append(sleeper_x[-1] + 0.5 * bay * np.arange(1, n_end + 1) / n_end)
        node_x = np.concatenate(parts)
        node_x[-1] = self.length
        sleeper_nodes = n_end + epb * np.arange(nb)
        n_nodes = node_x.size
        w = np.empty(n_nodes, dtype=int)
        t = np.empty(n_nodes, dtype=int)
        s = np.empty(nb, dtype=int)
        at_sleeper = np.full(n_nodes, -1)
        at_sleeper[sleeper_nodes] = np.arange(nb)
        d = 0
        for j in range(n_nodes):
            w[j], t[j] = d, d + 1
            d += 2
            if at_sleeper[j] >= 0:
                s[at_sleeper[j]] = d
                d += 1
        return _Layout(node_x, sleeper_x, sleeper_nodes, w, t, s, d)

    # ------------------------------------------------------------------ matrices
    def rail_element_matrices(self, element_length: float | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
        """Timoshenko element stiffness (eq 6.2) and consistent mass with rotary inertia.

        Parameters
        ----------
        element_length:
            Element length [m]; default ``bay / elements_per_bay``.

        Returns
        -------
        k, m:
            ``(4, 4)`` each over ``(w1, θ1, w2, θ2)`` [N/m, N, N m] and [kg, kg m, kg m²].
        """
        L = self.bay / self.elements_per_bay if element_length is None else element_length
        check_positive("element_length", L, "m")
        p = self.phi(L)
        p_mass = p if self.mass_model == "timoshenko" else 0.0
        return (timoshenko_stiffness(self.EI, L, p),
                timoshenko_mass(self.mu, self.rho * self.I, L, p_mass))

    def _check_scale(self, key: str, scale: np.ndarray | None) -> np.ndarray:
        if scale is None:
            return np.ones(self.n_sleepers)
        a = np.asarray(scale, dtype=float)
        if a.shape != (self.n_sleepers,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ModelError(key, scale,
                             f"{self.n_sleepers} finite factors >= 0, one per sleeper")
        return a

    def assemble(self, ballast_scale: np.ndarray | None = None,
                 pad_scale: np.ndarray | None = None) -> FEAssembly:
        """Global M, C, K of rail, pads, sleepers and ballast (linear: all in contact).

        Parameters
        ----------
        ballast_scale:
            Factor on ``k_ballast`` and ``c_ballast`` per sleeper, ``(n_sleepers,)``, default
            ones; 0 = hung sleeper (docs/model.md §6, see ``defects.ballast_scale``).
        pad_scale:
            Factor on ``k_pad`` and ``c_pad`` per sleeper, ``(n_sleepers,)``, default ones
            (0 = pad lifted off; used by the static lift-off iteration).

        Returns
        -------
        FEAssembly
            Dense symmetric banded matrices and DOF maps.
        """
        bs = self._check_scale("track.ballast_scale", ballast_scale)
        ps = self._check_scale("track.pad_scale", pad_scale)
        lay = self._layout
        n = lay.n_dof
        M, C, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        lengths = np.diff(lay.node_x)
        cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        for e, L in enumerate(lengths):
            key = round(float(L), 12)
            if key not in cache:
                cache[key] = self.rail_element_matrices(float(L))
            ke, me = cache[key]
            d = np.array([lay.w_dofs[e], lay.theta_dofs[e], lay.w_dofs[e + 1],
                          lay.theta_dofs[e + 1]])
            K[np.ix_(d, d)] += ke
            M[np.ix_(d, d)] += me
        r = lay.w_dofs[lay.sleeper_nodes]
        s = lay.sleeper_dofs
        for A, v_pad, v_bal in ((K, self.k_pad, self.k_ballast),
                                (C, self.c_pad, self.c_ballast)):
            kp = v_pad * ps
            A[r, r] += kp
            A[s, s] += kp + v_bal * bs
            A[r, s] -= kp
            A[s, r] -= kp
        M[s, s] += self.m_sleeper
        return FEAssembly(M, C, K, lay.w_dofs.copy(), lay.theta_dofs.copy(), s.copy(),
                          lay.sleeper_nodes.copy(), lay.node_x.copy(), lay.sleeper_x.copy(),
                          bs, ps)

    # ------------------------------------------------------------------ interpolation
    def _locate(self, x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Element index, local coordinate and element length of points ``x`` [m]."""
        xs = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(xs)) or np.any(xs < 0.0) or np.any(xs > self.length):
            raise ModelError("x", x, f"positions within the rail [0, {self.length:g}] m")
        nodes = self._layout.node_x
        e = np.clip(np.searchsorted(nodes, xs, side="right") - 1, 0, nodes.size - 2)
        L = nodes[e + 1] - nodes[e]
        return e, (xs - nodes[e]) / L, L

    def _element_dofs(self, e: np.ndarray) -> np.ndarray:
        lay = self._layout
        return np.stack([lay.w_dofs[e], lay.theta_dofs[e], lay.w_dofs[e + 1],
                         lay.theta_dofs[e + 1]], axis=-1)

    def _weights(self, x: np.ndarray | float, which: str) -> tuple[np.ndarray, np.ndarray]:
        e, xi, L = self._locate(x)
        dofs = self._element_dofs(e)
        wts = np.empty(dofs.shape)
        for Lk in np.unique(L):
            on = L == Lk
            Nw, _, _, dNt = timoshenko_shape_functions(xi[on], float(Lk), self.phi(float(Lk)))
            wts[on] = Nw if which == "w" else -self.EI * dNt
        return dofs, wts

    def contact_weights(self, x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """DOFs and weights of the rail deflection at points ``x`` [m] from the left end.

        The rail deflection is ``w(x) = weights · u[dofs]`` with the element's Timoshenko
        displacement shape functions ``N_w`` (cubic, Φ-dependent; Hermite at Φ = 0), the same
        functions that build the mass matrix; the consistent nodal load of a downward point
        force ``P`` at ``x`` is ``P · weights`` on ``dofs``. A point on a node belongs to the
        element on its right (the weights are then 1 on that node's ``w`` and 0 elsewhere).

        Parameters
        ----------
        x: positions [m], scalar or shape ``(...)``, within ``[0, length]``.

        Returns
        -------
        dofs: ``(..., 4)`` int, the element's ``(w1, θ1, w2, θ2)`` DOFs.
        weights: ``(..., 4)`` [-, m].
        """
        return self._weights(x, "w")

    def contact_matrix(self, x: np.ndarray | float) -> np.ndarray:
        """Dense contact matrix ``S`` ``(n, n_points)`` of points ``x`` [m] (the columns of
        :meth:`contact_weights`): rail deflections ``Sᵀ u``, consistent loads ``S P``."""
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        dofs, w = self.contact_weights(xs)
        S = np.zeros((self._layout.n_dof, xs.size))
        np.add.at(S, (dofs, np.arange(xs.size)[:, None]), w)
        return S

    def moment_weights(self, x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """DOFs and weights of the sagging rail bending moment ``M = −E I dθ/dx`` at ``x``.

        ``M(x) = weights · u[dofs]`` [N m] (linear within an element). Same shapes as
        :meth:`contact_weights`; weights in [N, N m].
        """
        return self._weights(x, "M")

    def local_flexibility(self, x: np.ndarray | float) -> np.ndarray:
        """Static in-element flexibility at ``x`` [m/N]: what the shape functions miss.

        The rail deflection under a point force ``P`` at ``x`` is, statically and exactly,
        ``contact_weights(x) · u + local_flexibility(x) · P``: the added term is the
        deflection under the load of the element clamped at both nodes (computed exactly by
        splitting it at ``x`` into two Timoshenko elements). It is 0 on nodes and at most
        ≈ ``l / (4 κGA) + l³ / (192 EI)`` mid-element (4.1e-10 m/N for 0.3 m elements,
        3.7 % of the static point flexibility), dominated by the shear kink and O(l). With
        ``interior_flexibility`` it is a massless compliance in series with each wheel's
        Hertz spring (the element's own modes lie above the model's band; a polynomial of
        degree 6 in the element coordinate, :attr:`FixedMesh.flexibility_coeffs`); the
        thesis does not add it (docs/model.md §5.4).

        Parameters
        ----------
        x: positions [m], scalar or ``(...)``.

        Returns
        -------
        ``(...)`` [m/N], >= 0.
        """
        e, xi, L = self._locate(x)
        a = np.maximum(xi * L, 1e-12 * L)
        b = np.maximum((1.0 - xi) * L, 1e-12 * L)
        EI = self.EI

        def parts(le: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            p = 12.0 * EI / (self.shear_stiffness * le**2)
            c = EI / (le**3 * (1.0 + p))
            return 12.0 * c, 6.0 * le * c, le**2 * (4.0 + p) * c

        ka_ww, ka_wt, ka_tt = parts(a)
        kb_ww, kb_wt, kb_tt = parts(b)
        k00 = ka_ww + kb_ww
        k01 = -ka_wt + kb_wt
        k11 = ka_tt + kb_tt
        g = k11 / (k00 * k11 - k01**2)
        on_node = (xi <= 1e-12) | (xi >= 1.0 - 1e-12)
        return np.where(on_node, 0.0, g)

    # ------------------------------------------------------------------ time domain
    @property
    def discrete_supports(self) -> bool:
        """The rail rests on sleepers."""
        return True

    def fixed_mesh(self):
        """The :class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh` of this track for the
        integrators.

        With ``moving_window`` the mesh follows the vehicle: each time it has advanced one
        bay the state moves one bay (``2 elements_per_bay + 1`` DOFs) back, the far bay
        restarting at rest under its own weight
        (:class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh`).

        ``K``/``C``: the rail alone (the pads and ballast are support elements, evaluated
        per step with the per-realisation ballast factors and, with ``lift_off``, without
        tension); own weight ``g M r`` on rail and sleepers; the rail moment at the wheels;
        pad and ballast forces recorded for the sleepers inside the recording window.

        Raises
        ------
        ModelError
            For a non-uniform mesh (odd ``elements_per_bay``: the half-bay overhangs would
            have other elements than the bays; the kernels need one element length).
        """
        if not self.uniform_mesh:
            raise ModelError("track.elements_per_bay", self.elements_per_bay,
                             "an even number (a uniform mesh, for the time-domain kernels)")
        zeros = np.zeros(self.n_sleepers)
        rail = self.assemble(zeros, zeros)
        full = self.assemble()
        lay = self._layout
        L = self.element_length
        p = self.phi(L)
        coeffs = polynomial_coefficients(
            lambda xi: timoshenko_shape_functions(xi, L, p)[0], 3)
        moment = polynomial_coefficients(
            lambda xi: -self.EI * timoshenko_shape_functions(xi, L, p)[3], 1)
        e = np.arange(lay.node_x.size - 1)
        flex = None
        if self.interior_flexibility:  # the same for every element of the uniform mesh
            x0 = float(lay.node_x[lay.node_x.size // 2])
            flex = flexibility_coefficients(lambda xi: self.local_flexibility(x0 + xi * L))
        lo, hi = self.recording_window
        rec = np.flatnonzero((lay.sleeper_x >= lo) & (lay.sleeper_x <= hi))
        return FixedMesh(
            M=rail.M, K=rail.K, C=rail.C, gravity=GRAVITY * full.M @ full.rigid_translation,
            x_start=0.0, element_length=L, element_dofs=self._element_dofs(e),
            shape_coeffs=coeffs, moment_coeffs=moment,
            support_dofs=np.stack([lay.w_dofs[lay.sleeper_nodes], lay.sleeper_dofs], axis=1),
            support_constants=(self.k_pad, self.c_pad, self.k_ballast, self.c_ballast),
            lift_off=bool(self.lift_off),
            record_sleepers=(int(rec[0]), int(rec[-1]) + 1) if rec.size else (0, 0),
            window_bay=float(self.bay) if self.moving_window else 0.0,
            window_dofs=2 * self.elements_per_bay + 1 if self.moving_window else 0,
            flexibility_coeffs=flex)

    # ------------------------------------------------------------------ forces
    def support_forces(self, u: np.ndarray, udot: np.ndarray | None = None,
                       ballast_scale: np.ndarray | None = None,
                       pad_scale: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Compressive pad and ballast forces per sleeper [N].

        Pad: ``F_p = k_p Δ_p + c_p dΔ_p/dt``, ``Δ_p = w_rail − z_sleeper``; ballast:
        ``F_b = s (k_b z + c_b dz/dt)`` with the support factor ``s``. With ``lift_off`` each
        force is ``max(F, 0)`` while its compression ``Δ > 0`` and 0 otherwise.

        Parameters
        ----------
        u, udot: DOF displacements [m, rad] and velocities, ``(..., n)``; ``udot`` default 0.
        ballast_scale, pad_scale: ``(n_sleepers,)`` support factors, default ones.

        Returns
        -------
        pad, ballast: ``(..., n_sleepers)`` [N], compression positive.
        """
        lay = self._layout
        bs = self._check_scale("track.ballast_scale", ballast_scale)
        ps = self._check_scale("track.pad_scale", pad_scale)
        u = np.asarray(u, dtype=float)
        v = np.zeros_like(u) if udot is None else np.asarray(udot, dtype=float)
        r, s = lay.w_dofs[lay.sleeper_nodes], lay.sleeper_dofs
        return support_element_forces(u[..., r] - u[..., s], v[..., r] - v[..., s],
                                      u[..., s], v[..., s], self.k_pad, self.c_pad,
                                      self.k_ballast, self.c_ballast, ps, bs, self.lift_off)

    def load_vector(self, load_positions: np.ndarray | float, loads: np.ndarray | float
                    ) -> np.ndarray:
        """Consistent nodal load vector [N, N m] of downward point forces, ``(n,)``.

        Parameters
        ----------
        load_positions: ``(n_loads,)`` [m] from the left end. loads: ``(n_loads,)`` [N].
        """
        xs = np.atleast_1d(np.asarray(load_positions, dtype=float))
        P = np.broadcast_to(np.atleast_1d(np.asarray(loads, dtype=float)), xs.shape)
        if not np.all(np.isfinite(P)):
            raise ModelError("loads", loads, "finite forces [N]")
        dofs, w = self.contact_weights(xs)
        f = np.zeros(self._layout.n_dof)
        np.add.at(f, dofs.ravel(), (w * P[:, None]).ravel())
        return f

    def static_response(self, load_positions: np.ndarray | float,
                        loads: np.ndarray | float, *,
                        ballast_scale: np.ndarray | None = None,
                        self_weight: bool = False) -> StaticResponse:
        """Static deflection and support forces under downward point loads (``K u = f``).

        Parameters
        ----------
        load_positions:
            ``(n_loads,)`` [m] from the left rail end.
        loads:
            ``(n_loads,)`` downward forces [N] (a scalar is broadcast).
        ballast_scale:
            ``(n_sleepers,)`` support factors (0 = hung sleeper), default ones.
        self_weight:
            Add gravity (g = 9.81 m/s²) on rail and sleepers as the consistent load
            ``g M r`` (``r`` the rigid downward translation).

        Returns
        -------
        StaticResponse
            With ``lift_off`` the no-tension problem is solved by an active-set iteration:
            elements in tension are removed and the system re-solved until no active element
            is in tension and no removed one is compressed. A sleeper with neither element
            active carries no load and is held at ``z = 0``.
        """
        bs = self._check_scale("track.ballast_scale", ballast_scale)
        xs = np.atleast_1d(np.asarray(load_positions, dtype=float))
        f = self.load_vector(xs, loads)
        lay = self._layout
        if self_weight:
            base = self.assemble(bs)
            f = f + GRAVITY * base.M @ base.rigid_translation
        def solve(pad_on, bal_on):
            asm = self.assemble(bs * bal_on, pad_on.astype(float))
            return asm, self._solve(asm, f, pad_on | bal_on)

        def compressions(state):
            u = state[1]
            r, s = lay.w_dofs[lay.sleeper_nodes], lay.sleeper_dofs
            return u[r] - u[s], u[s]

        (asm, u), _, _ = lift_off_active_set(solve, compressions, bs, self.lift_off)
        pad, bal = self.support_forces(u, ballast_scale=asm.ballast_scale,
                                       pad_scale=asm.pad_scale)
        dofs, w = self.contact_weights(xs)
        mdofs, mw = self.moment_weights(xs)
        under = np.sum(w * u[dofs], axis=-1)
        if self.interior_flexibility:  # each load's own deflection inside its element
            under = under + self.local_flexibility(xs) * np.broadcast_to(
                np.asarray(loads, dtype=float), xs.shape)
        return StaticResponse(u, u[lay.w_dofs], under, np.sum(mw * u[mdofs], axis=-1),
                              pad, bal, asm)

    def _solve(self, asm: FEAssembly, f: np.ndarray, sleeper_held: np.ndarray) -> np.ndarray:
        """Banded Cholesky solve of ``K u = f``; free sleepers (no element) held at 0."""
        K = asm.K.copy()
        f = f.copy()
        free = asm.sleeper_dofs[~sleeper_held]
        K[free, :] = 0.0
        K[:, free] = 0.0
        K[free, free] = 1.0
        f[free] = 0.0
        p = asm.half_bandwidth
        n = asm.n_dof
        ab = np.zeros((p + 1, n))  # upper form for solveh_banded
        for d in range(p + 1):
            ab[p - d, d:] = np.diagonal(K, offset=d)
        try:
            return scipy.linalg.solveh_banded(ab, f)
        except np.linalg.LinAlgError as exc:
            raise ModelError("track.ballast_scale", asm.ballast_scale.tolist(),
                             "a support that holds the rail (the stiffness is singular)"
                             ) from exc

    def n_dof_estimate(self) -> int:
        """2 per rail node and 1 per sleeper."""
        n_bays = int(round(float(self.length) / float(self.bay)))
        return 2 * (n_bays * int(self.elements_per_bay) + 1) + n_bays

    # ------------------------------------------------------------------ runs on the mesh
    def start_position(self, wheel_x: np.ndarray, warmup: float, distance: float,
                       hung: bool) -> float:
        """The leading wheel's track coordinate [m] at ``t = 0``.

        Fixed rail: recording starts when the **rear wheel reaches** ``record_margin``, so
        the leading wheel starts at ``record_margin - warmup - wheel_x.min()``; ``warmup``
        must leave the rear wheel on the rail and the leading wheel must stay within
        ``length - record_margin``. Moving window: the vehicle rides mid-window, its rear
        wheel at least ``record_margin`` from the window's start (hung sleepers and random
        supports are defined along the whole run in track coordinates and move with the
        window: ``ensembles.case_plan.support_layout``; ``hung`` is not used).

        A fixed ``start_offset`` ``s`` [m] is added to the result (the vehicle starts ``s``
        further along the sleepers; the rear wheel then reaches ``record_margin + s`` when
        recording starts); with ``"uniform"`` each realisation adds its own offset in the
        kernel (``ensembles.case_plan``), so the run is checked for an offset of a bay."""
        rear = float(np.min(wheel_x))
        lo, hi = self.recording_window
        var = self.support_variability
        fixed = 0.0 if var.random_offset else float(var.start_offset)
        extra = var.max_offset(self.bay) - fixed  # what a realisation may add
        if self.moving_window:
            x_lead0 = max(0.5 * (self.length - rear), lo - rear) + fixed
            if x_lead0 + extra + self.bay > hi:
                raise ModelError("track.length", self.length,
                                 f">= {2 * lo - rear + 2 * self.bay:g} m for a moving window "
                                 "with this vehicle and start offset (record_margin each "
                                 "side)")
            return x_lead0
        x_lead0 = lo - rear - warmup + fixed
        if x_lead0 + rear < 0.0:
            raise ModelError("run.warmup", warmup,
                             f"<= record_margin = {lo:g} m on fe-discrete (recording starts "
                             "when the rear wheel reaches record_margin; the wheels start "
                             "on the rail)")
        if x_lead0 + extra + distance > hi + 1e-9:
            raise ModelError("run.distance", distance,
                             f"<= {hi - x_lead0 - extra:.6g} m on this fe-discrete track (the "
                             "leading wheel must stay within length - record_margin = "
                             f"{hi:g} m, start offset included)")
        return x_lead0

    def flat_phase_range(self, flat) -> tuple[float, str]:
        """A wheel flat's ``phase`` lies in ``[0, bay)`` [m]: the first impact's offset past
        the sleeper (:meth:`defect_sites`)."""
        return float(self.bay), "the first impact's offset past the sleeper"

    def check_flats(self, flats) -> None:
        """Refuse ``track.start_offset = "uniform"`` with a wheel flat (the flat's
        ``defect.phase`` already places its impact in the bay), then a numeric phase
        outside ``[0, bay)`` (:meth:`TrackModel.check_flats`)."""
        if flats and self.support_variability.random_offset:
            raise ModelError("track.start_offset", "uniform",
                             "a fixed offset with a wheel flat (its defect.phase = 'uniform' "
                             "already places the impact anywhere in the bay)")
        super().check_flats(flats)

    def defect_sites(self, wheel_x: np.ndarray, x_lead0: float, warmup: float,
                     distance: float, defects) -> DefectSites:
        """Wheel flat: the first impact falls ``phase`` past sleeper ``k0``, the first
        sleeper at least half a bay ahead of the flatted wheel when recording starts, and
        recording ends just before the second impact (one circumference later). Dipped
        joint: positions are measured from the sleeper nearest mid-track; no wheel may start
        on a numeric apex's dip (:func:`~taichi_rail.defects.check_joint_start`)."""
        n_sx = self.n_sleepers + (int(distance / self.bay) + 2 if self.moving_window else 0)
        sx = self.bay * (0.5 + np.arange(n_sx))  # track coordinates (= mesh at t = 0)
        flat_origin = joint_origin = record_end = None
        wheel = 0
        if defects.flats:
            flat = defects.flats[0].flat
            wheel = flat.wheel
            for spec in defects.flats:
                if not 0 <= spec.flat.wheel < len(wheel_x):
                    raise ModelError("defect.wheel", spec.flat.wheel,
                                     f"a wheel index < {len(wheel_x)}")
            at_start = x_lead0 + warmup + wheel_x[wheel]
            k0 = int(np.searchsorted(sx, at_start + 0.5 * self.bay))
            if k0 >= sx.size:
                raise ModelError("run.warmup", warmup, "a run whose flatted wheel meets a "
                                 "sleeper inside the recording window")
            flat_origin = float(sx[k0])
            record_end = flat_origin + flat.period - 0.05
            last = flat_origin + self.bay + flat.length
            if x_lead0 + wheel_x[wheel] + distance < last:
                raise ModelError("run.distance", distance,
                                 f">= {last - x_lead0 - wheel_x[wheel]:.4g} m (the flatted "
                                 "wheel must pass its first impact in any phase)")
        if defects.joints:
            joint_origin = float(sx[np.argmin(np.abs(sx - 0.5 * self.length))])
            # the wheels' track positions during the recording window
            lo, hi = x_lead0 + warmup + float(np.min(wheel_x)), x_lead0 + distance
            for spec in defects.joints:
                if isinstance(spec.position, float) and not (
                        lo - spec.half_length <= spec.position <= hi + spec.half_length):
                    raise ModelError("defect.position", spec.position,
                                     f"a dipped-joint apex within [{lo - spec.half_length:.4g}, "
                                     f"{hi + spec.half_length:.4g}] m, where the wheels pass "
                                     "during the recording window")
                if isinstance(spec.position, float):
                    check_joint_start(spec.position, spec.half_length, x_lead0 + wheel_x)
        if defects.hung:
            self._check_hung_sleepers(sx, wheel_x, x_lead0, warmup, distance, defects.hung)
        return DefectSites(flat_origin, joint_origin, record_end, wheel)

    HUNG_REACH_BAYS = 5
    """A hung sleeper further than this many bays from every sleeper the wheels pass while
    recording is refused: it does nothing the run records. Measured on the default track
    (a wheel at rest over sleeper k, static deflection under it): hanging sleeper k + d
    changes it by 0.75, 0.25, 2.0e-2, 8.1e-5, 1.0e-3, 3.2e-4 for d = 0 … 5 and 2.3e-5,
    2.1e-7 for d = 6, 7; sleepers 0 and 69 changed a run by 2e-7."""

    def recorded_stretch(self, wheel_x: np.ndarray, x_lead0: float, warmup: float,
                         distance: float) -> tuple[float, float]:
        """``(lo, hi)`` [m]: where the sleepers passed while recording lie, in sleeper
        coordinates (the recording window of a fixed mesh; with the moving window the
        wheels' track positions from the end of the warm-up to the end of the run)."""
        if self.moving_window:
            return x_lead0 + warmup + float(np.min(wheel_x)), x_lead0 + distance
        return self.recording_window

    def _check_hung_sleepers(self, sx: np.ndarray, wheel_x: np.ndarray, x_lead0: float,
                             warmup: float, distance: float, hung) -> None:
        """:class:`ModelError` for a listed hung sleeper (``defect.sleepers``) more than
        :attr:`HUNG_REACH_BAYS` bays from the sleepers passed while recording (the
        recording window of a fixed mesh; the wheels' track positions with the moving
        window, as the drawn ones, :func:`taichi_rail.realisation_inputs.draw`)."""
        lo, hi = self.recorded_stretch(wheel_x, x_lead0, warmup, distance)
        reach = self.HUNG_REACH_BAYS * self.bay
        for h in hung:
            if h.sleepers is None:
                continue
            far = [k for k in h.sleepers if 0 <= k < sx.size
                   and not lo - reach <= sx[k] <= hi + reach]
            if far:
                first = int(np.searchsorted(sx, lo - reach - 1e-9))
                last = int(np.searchsorted(sx, hi + reach + 1e-9)) - 1
                raise ModelError("defect.sleepers", list(h.sleepers),
                                 f"sleeper indices in [{first}, {last}]: within "
                                 f"{self.HUNG_REACH_BAYS} bays of the sleepers the wheels pass "
                                 f"while recording; the run records nothing of {far})")
