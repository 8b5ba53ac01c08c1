"""The time-domain problem of a vehicle moving over a track on a mesh fixed in space.

``fe-discrete`` (thesis Ch. 6) and ``bridge`` (Ch. 7) do not travel with the vehicle: the
wheels move over a fixed finite-element mesh, so the rail displacement under wheel ``j`` and
the consistent nodal load of its contact force come from the shape functions of the element
the wheel is on at that instant (docs/model.md §5.4). A track describes itself to the engine by a
:class:`FixedMesh`; :func:`build_mesh_model` couples it with the vehicle into a
:class:`MeshEnsembleModel`, which implements the same protocol as
:class:`~taichi_rail.co_moving_model.EnsembleModel`
(:class:`~taichi_rail.time_domain_model.TimeDomainModel`), the time ``t`` mattering where
the wheel positions do (the numpy reference integrates it; the Taichi kernel uses
:class:`~taichi_rail.kernels.MeshTrackHook`).

Equations (track part, ``n_t`` DOFs, downward positive, from the unstressed state):
``M u'' = f_g - K u - C u' - f_s(u, u') + Σ_j N(x_j(t)) P_j`` with the consistent (banded) mass
``M``, the linear stiffness ``K`` and damping ``C`` of everything but the support elements,
the own weight ``f_g``, the support elements' forces ``f_s`` (pads between rail node and sleeper,
ballast between sleeper and ground, per-realisation ballast factors for hung sleepers, no
tension with ``lift_off``) and the shape functions ``N`` of the element under wheel ``j``. A
wheel off the mesh (the bridge's rigid approaches) rolls on rigid ground: no rail displacement,
no load. ``M`` is factorised once (banded Cholesky) and solved per stage.

Moving forces (``prescribed``): the contact forces are the constant loads, with no vehicle
DOFs (docs/model.md §4 ``moving-force``, for validation against Frýba's series).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from scipy import sparse
from scipy.sparse import linalg as sparse_linalg

from .co_moving_model import (
    EnsembleState,
    hertz_force,
    hertz_slope,
    newton_converged,
    vehicle_arrays,
)
from .contact import (
    check_series,
    series_hertz_force,
    series_linear_force,
    static_compression,
)
from .errors import ModelError
from .integrators import get_integrator, state_eigenvalues
from .integrators import step_bound as damped_step_bound
from .supports import lift_off_active_set
from .tracks.fixed_mesh_description import FixedMesh

if TYPE_CHECKING:
    from .implicit import TrackOperators
    from .kernels.contract import TrackHook

PAD_MAX, BALLAST_MAX, RAIL_MOMENT_MAX = range(3)
"""Columns of the track statistics (R, 3 + n_probes): max pad and ballast force [N] over the
recorded sleepers, max sagging rail moment under any wheel on the mesh [N m]; then the max of
each probe (:attr:`FixedMesh.probes`)."""
N_TRACK_STATS_BASE = 3


@dataclass(frozen=True)
class SupportLayout:
    """The columns of the per-realisation support array ``support`` (R, width) of a mesh
    with random supports (docs/model.md §6, "Random supports").

    Columns ``[0, sequence)``: ballast factors [-] of the sleepers from the mesh's first
    (0: a hung sleeper); with ``pads`` the next ``sequence`` columns: pad factors [-]; with
    ``offsets`` the last column: the realisation's start offset [m] (its wheels are that far
    further along the mesh, ``track.start_offset = "uniform"``). ``sequence`` is ``n_s`` on
    a fixed mesh; on a moving window it covers every sleeper the window meets, in track
    order: each advance of the window drops the first column of each block (:meth:`shift`),
    so columns ``[0, n_s)`` are always the sleepers under the window. Without a layout
    (``MeshEnsembleModel.supports = None``) the array is the ballast factors (R, n_s) alone.
    """

    n_s: int
    sequence: int
    pads: bool = False
    offsets: bool = False

    @property
    def width(self) -> int:
        """Columns of the array."""
        return self.sequence * (2 if self.pads else 1) + (1 if self.offsets else 0)

    def split(self, support: np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        """Ballast factors (R, n_s) and pad factors (R, n_s) (1.0 without ``pads``) of the
        sleepers under the current window."""
        n, q = self.n_s, self.sequence
        return support[:, :n], (support[:, q:q + n] if self.pads else 1.0)

    def shift(self, support: np.ndarray) -> None:
        """One advance of a moving window in place on ``support`` (R, width): each block
        moves one column towards its start (its last column keeps its value)."""
        q = self.sequence
        for start in (0, q) if self.pads else (0,):
            block = support[:, start:start + q]
            block[:, :-1] = block[:, 1:].copy()


@dataclass(frozen=True)
class MeshEnsembleModel:
    """A vehicle (or moving forces) on a :class:`FixedMesh`: the arrays both integrators use;
    the fixed meshes' :class:`~taichi_rail.time_domain_model.TimeDomainModel`.

    Attributes: as :class:`~taichi_rail.co_moving_model.EnsembleModel` for the vehicle part
    (``n_v``, ``wheel_dofs``, ``A_K``, ``A_C``, ``g_v``, ``W``, ``wheel_x``, ``static_loads``,
    ``k_H``, ``delta_s``, ``c_H``, ``linear``, ``speed``), plus ``mesh``; ``x_lead0``, the
    leading wheel's track coordinate at ``t = 0`` [m]; ``prescribed`` (moving forces: the
    contact forces are the static loads); ``M_v``, ``K_v`` (vehicle mass and stiffness, for
    the stability bound); ``n_t`` and ``n_w``; ``supports``: the :class:`SupportLayout` of
    the per-realisation support array (``None``: ballast factors (R, n_s) only). With an
    interior flexibility (:attr:`FixedMesh.flexibility_coeffs`) the contact law acts on the
    Hertz compression ``delta - g(x_j) P_j`` (:meth:`contact_forces`).
    """

    n_v: int
    n_t: int
    n_w: int
    wheel_dofs: np.ndarray
    A_K: np.ndarray
    A_C: np.ndarray
    g_v: np.ndarray
    W: np.ndarray
    M_v: np.ndarray
    K_v: np.ndarray
    wheel_x: np.ndarray
    static_loads: np.ndarray
    k_H: np.ndarray
    delta_s: np.ndarray
    c_H: float
    linear: bool
    speed: float
    mesh: FixedMesh
    x_lead0: float
    prescribed: bool = False
    supports: SupportLayout | None = None

    def position_offset(self, support: np.ndarray | None) -> float | np.ndarray:
        """The ``offset`` argument [m] that puts each realisation's wheels where its start
        offset (the support array's last column, :class:`SupportLayout`) has them: 0.0
        without per-realisation offsets, else ``-offsets`` (R, 1)."""
        if support is None or self.supports is None or not self.supports.offsets:
            return 0.0
        return -np.asarray(support, dtype=float)[:, -1:]

    def split_support(self, support_scale: np.ndarray | None, R: int
                      ) -> tuple[np.ndarray, np.ndarray | float]:
        """Ballast (R, n_s) and pad factors ((R, n_s) or 1.0) of a support array (default
        ones; :class:`SupportLayout`)."""
        n_s = self.mesh.n_s
        if support_scale is None:
            return np.ones((R, n_s)), 1.0
        if self.supports is None:
            return support_scale, 1.0
        return self.supports.split(support_scale)

    @property
    def n(self) -> int:
        """State size per realisation ``n_v + n_t``."""
        return self.n_v + self.n_t

    @property
    def n_track_stats(self) -> int:
        """Columns of the track statistics (:data:`PAD_MAX` …, then the probes)."""
        return N_TRACK_STATS_BASE + len(self.mesh.probes)

    def wheel_positions(self, t: float, offset: float = 0.0) -> np.ndarray:
        """Mesh coordinates of the wheels at time ``t`` [s], (n_w,) [m], with a moving
        window advanced by ``offset`` [m]."""
        return self.x_lead0 + self.speed * t + self.wheel_x - offset

    def contact_force(self, delta: np.ndarray) -> np.ndarray:
        """Contact forces [N] for Hertz compressions ``delta`` (…, n_w) [m] (the plain law;
        with an interior flexibility see :meth:`contact_forces`)."""
        return hertz_force(self, delta)

    @property
    def interior_flexibility(self) -> bool:
        """Whether the mesh's interior flexibility is in series with the Hertz contact
        (:attr:`FixedMesh.flexibility_coeffs`; never for moving forces)."""
        return self.mesh.flexibility_coeffs is not None and not self.prescribed

    def local_flexibility(self, t: float = 0.0, offset: float | np.ndarray = 0.0
                          ) -> np.ndarray:
        """The interior flexibility ``g`` [m/N] under each wheel at time ``t`` [s], (n_w,)
        (or (R, n_w) for per-realisation ``offset`` (R, 1)); zeros without one."""
        if not self.interior_flexibility:
            return np.zeros(np.shape(self.wheel_positions(t, offset)))
        return self.mesh.flexibility_at(self.wheel_positions(t, offset))

    def series_force(self, delta: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Contact forces [N] for geometric compressions ``delta`` (…, n_w) [m] with the
        compliances ``g`` [m/N] in series with the Hertz springs
        (:func:`~taichi_rail.contact.series_hertz_force`, or the linearised law's closed form
        :func:`~taichi_rail.contact.series_linear_force`)."""
        if self.prescribed:
            return hertz_force(self, delta)
        if self.linear:
            return series_linear_force(delta, g, self.static_loads, self.k_H, self.delta_s)
        return series_hertz_force(delta, g, self.c_H)

    def contact_forces(self, y: np.ndarray, xi: np.ndarray, t: float = 0.0,
                       offset: float | np.ndarray = 0.0) -> np.ndarray:
        """Contact forces (R, n_w) [N] of states (R, n) with irregularity plus wheel
        defects ``xi`` (R, n_w) [m] at time ``t`` [s]: the law of :meth:`compression`, in
        series with the interior flexibility where the mesh has one."""
        delta = self.compression(y, xi, t, offset)
        if self.interior_flexibility:
            return self.series_force(delta, self.local_flexibility(t, offset))
        return self.contact_force(delta)

    def rail_under_wheels(self, y: np.ndarray, P: np.ndarray, t: float = 0.0,
                          offset: float | np.ndarray = 0.0) -> np.ndarray:
        """The rail displacement under each wheel (R, n_w) [m] with contact forces ``P``
        (R, n_w) [N]: :meth:`rail_displacement` plus ``g P`` with an interior flexibility
        (the recorded ``rail_displacement_max``)."""
        w = self.rail_displacement(y, t, offset)
        if self.interior_flexibility:
            w = w + self.local_flexibility(t, offset) * P
        return w

    def contact_slope(self, delta: np.ndarray) -> np.ndarray:
        """``dP/d delta`` [N/m] (0 for prescribed forces)."""
        return hertz_slope(self, delta)

    def contact_matrix(self, t: float, offset: float = 0.0) -> np.ndarray:
        """``S`` (n_t, n_w) at time ``t``: rail displacements ``Sᵀ u``, nodal loads ``S P``."""
        dofs, N, _ = self.mesh.weights_at(self.wheel_positions(t, offset))
        S = np.zeros((self.n_t, self.n_w))
        for j in range(self.n_w):
            np.add.at(S[:, j], dofs[j], N[j])
        return S

    def rail_displacement(self, y: np.ndarray, t: float = 0.0, offset: float = 0.0
                          ) -> np.ndarray:
        """Rail displacement under each wheel (R, n_w) [m] at time ``t`` [s]; ``offset`` may
        be per realisation, (R, 1) [m] (:meth:`position_offset`)."""
        dofs, N, _ = self.mesh.weights_at(self.wheel_positions(t, offset))
        u = y[:, self.n_v:]
        if dofs.ndim == 3:  # per-realisation positions: dofs (R, n_w, 4)
            vals = np.take_along_axis(u, dofs.reshape(u.shape[0], -1), axis=1)
            return np.sum(vals.reshape(dofs.shape) * N, axis=-1)
        return _rowwise(u[:, dofs], N)

    def rail_moment(self, y: np.ndarray, t: float = 0.0, offset: float = 0.0) -> np.ndarray:
        """Sagging rail moment under each wheel (R, n_w) [N m] (0 off the mesh)."""
        dofs, _, Mw = self.mesh.weights_at(self.wheel_positions(t, offset))
        u = y[:, self.n_v:]
        return _rowwise(u[:, dofs], Mw)

    def compression(self, y: np.ndarray, xi: np.ndarray, t: float = 0.0,
                    offset: float = 0.0) -> np.ndarray:
        """Hertz compressions (R, n_w) [m] for states (R, n) and irregularity plus wheel
        defects ``xi`` (R, n_w) [m] at time ``t`` [s]."""
        qw = y[:, self.wheel_dofs] if self.n_v else np.zeros_like(xi)
        return qw - xi - self.rail_displacement(y, t, offset)

    def window_offset(self, step: int, dt: float) -> float:
        """The moving window's advance [m] during step ``step`` (0 without a window); the
        kernel's ``window`` times the bay, with the same floating-point operations."""
        bay = self.mesh.window_bay
        if bay <= 0:
            return 0.0
        # + 1e-9: a boundary that falls on a whole step (s c dt = k bay) is taken at that
        # step by both integrators, whatever the rounding of the product
        return float(math.floor(float(step) * (self.speed * dt / bay) + 1e-9)) * bay

    def acceleration(self, y: np.ndarray, v: np.ndarray, P: np.ndarray, t: float = 0.0,
                     support_scale: np.ndarray | None = None, offset: float = 0.0
                     ) -> np.ndarray:
        """Accelerations (R, n) for states (R, n), forces (R, n_w) [N] at time ``t`` [s] with
        ballast factors ``support_scale`` (R, n_s) (default ones)."""
        nv, m = self.n_v, self.mesh
        R = y.shape[0]
        a = np.empty_like(y)
        if nv:
            a[:, :nv] = (self.g_v - y[:, :nv] @ self.A_K.T - v[:, :nv] @ self.A_C.T
                         - P @ self.W.T)
        u, ud = y[:, nv:], v[:, nv:]
        f = m.gravity - u @ m.K.T - ud @ m.C.T
        if m.n_s:
            scale, pad_scale = self.split_support(support_scale, R)
            pad, bal = m.support_forces(u, ud, scale, pad_scale)
            r, z = m.support_dofs[:, 0], m.support_dofs[:, 1]
            f[:, r] -= pad
            f[:, z] += pad - bal
        f += P @ self.contact_matrix(t, offset).T
        a[:, nv:] = f @ m.mass_inverse.T
        return a

    def track_record(self, y: np.ndarray, v: np.ndarray, t: float,
                     support_scale: np.ndarray | None = None, offset: float = 0.0
                     ) -> np.ndarray:
        """The track statistics' sample values (R, n_track_stats) at time ``t`` [s]."""
        nv, m = self.n_v, self.mesh
        R = y.shape[0]
        out = np.full((R, self.n_track_stats), -np.inf)
        u, ud = y[:, nv:], v[:, nv:]
        lo, hi = m.record_sleepers
        if m.n_s and hi > lo:
            scale, pad_scale = self.split_support(support_scale, R)
            pad, bal = m.support_forces(u, ud, scale, pad_scale)
            out[:, PAD_MAX] = np.max(pad[:, lo:hi], axis=1)
            out[:, BALLAST_MAX] = np.max(bal[:, lo:hi], axis=1)
        out[:, RAIL_MOMENT_MAX] = np.max(self.rail_moment(y, t, offset), axis=1)
        for k, (_, dofs, w) in enumerate(m.probes):
            out[:, N_TRACK_STATS_BASE + k] = u[:, dofs] @ w
        return out

    # the time-domain model protocol's track part (taichi_rail.time_domain_model;
    # docs/architecture.md, "One model, two domains")
    def contact_law(self, delta: np.ndarray, t: float = 0.0,
                    offset: float | np.ndarray = 0.0) -> np.ndarray:
        """Contact forces (R, n_w) [N] for geometric compressions ``delta`` (R, n_w) [m] at
        time ``t`` [s]: :meth:`series_force` with the interior flexibility under the wheels
        where the mesh has one, else the plain law."""
        if self.interior_flexibility:
            return self.series_force(delta, self.local_flexibility(t, offset))
        return self.contact_force(delta)

    def shift_window(self, y: np.ndarray, v: np.ndarray, a: np.ndarray,
                     support: np.ndarray | None) -> None:
        """One advance of the moving window in place: the track part of ``y, v, a`` (R, n)
        (:meth:`FixedMesh.shift`) and, with a :class:`SupportLayout`, the support array
        (:meth:`SupportLayout.shift`)."""
        nv = self.n_v
        self.mesh.shift(y[:, nv:], v[:, nv:], a[:, nv:])
        if self.supports is not None and support is not None:
            self.supports.shift(support)

    def track_hook_type(self) -> type[TrackHook]:
        """The kernel's hook of every fixed mesh,
        :class:`~taichi_rail.kernels.fixed_mesh_hook.MeshTrackHook`."""
        from .kernels.fixed_mesh_hook import MeshTrackHook

        return MeshTrackHook

    def initial_state(self, xi0: np.ndarray, support: np.ndarray | None = None
                      ) -> EnsembleState:
        """Static equilibrium at rest (:func:`static_equilibrium`) for irregularity and wheel
        defects ``xi0`` (R, n_w) [m] and the support array ``support`` (kept in the state,
        float64; ``None``: nominal supports), with its contact forces
        (:meth:`contact_forces`, each realisation's start offset applied)."""
        y = np.ascontiguousarray(static_equilibrium(self, xi0, support))
        force = np.ascontiguousarray(self.contact_forces(y, xi0, 0.0,
                                                         self.position_offset(support)))
        sup = None if support is None else np.ascontiguousarray(support, dtype=np.float64)
        return EnsembleState(y=y, v=np.zeros_like(y), a_prev=np.zeros_like(y), force=force,
                             support=sup)

    def implicit_step_limits(self, element_steps: int) -> dict[str, float]:
        """``"mesh"``: the time [s] a wheel takes to cross one element over
        ``element_steps`` (the consistent load moves through the shape functions, whose
        derivatives jump at the nodes)."""
        return {"mesh": self.mesh.element_length / (self.speed * element_steps)}

    def implicit_track(self, c_v: float, c_d: float) -> TrackOperators:
        """The track operators on the mesh of the effective matrix ``M + c_v C + c_d K``
        (the integrator's operator coefficients ``c_v`` [s], ``c_d`` [s²];
        :func:`~taichi_rail.implicit.mesh_track_operators`)."""
        from .implicit import mesh_track_operators

        return mesh_track_operators(self, c_v, c_d)


def build_mesh_model(system, *, x_lead0: float) -> MeshEnsembleModel:
    """The :class:`MeshEnsembleModel` of ``system`` (a track with ``fixed_mesh()``) with the
    leading wheel at track coordinate ``x_lead0`` [m] at ``t = 0``."""
    from .system import assemble_vehicle_part

    mesh = system.track.fixed_mesh()
    vm, k_H, static, prescribed = assemble_vehicle_part(system)
    nv = vm.n_dof if vm is not None else 0
    c_H = system.contact.c_H
    if nv:
        A_K, A_C, g_v, W = vehicle_arrays(vm)
        M_v, K_v, wd, wx = vm.M, vm.K, np.asarray(vm.wheel_dofs), np.asarray(vm.wheel_x)
    else:
        z = np.zeros((0, 0))
        A_K = A_C = M_v = K_v = z
        g_v = np.zeros(0)
        W = np.zeros((0, static.size))
        wd = np.full(static.size, -1, dtype=np.int64)
        wx = np.asarray(system.train.wheel_x, dtype=float)
    if mesh.flexibility_coeffs is not None and not prescribed:
        xi = np.linspace(0.0, 1.0, 201)
        g_max = float(np.max(np.polynomial.polynomial.polyval(xi, mesh.flexibility_coeffs)))
        check_series(g_max, static, c_H)
    return MeshEnsembleModel(
        n_v=nv, n_t=mesh.n_t, n_w=static.size, wheel_dofs=wd.astype(np.int64), A_K=A_K,
        A_C=A_C, g_v=g_v, W=W, M_v=M_v, K_v=K_v, wheel_x=wx.astype(float),
        static_loads=np.asarray(static, dtype=float), k_H=np.asarray(k_H, dtype=float),
        delta_s=np.asarray(static_compression(static, c_H), dtype=float), c_H=float(c_H),
        linear=bool(system.contact.linear), speed=float(system.speed), mesh=mesh,
        x_lead0=float(x_lead0), prescribed=prescribed)


def max_frequency(model: MeshEnsembleModel, offsets: tuple[float, ...] = (0.0, 0.25, 0.5)
                  ) -> float:
    """Highest natural frequency ``omega_max`` [rad/s] of the undamped linearised system, all
    support elements active, over the wheel positions that matter: where the wheels are at
    ``t = 0`` and with the leading wheel at mid-mesh, each shifted by ``offsets`` element
    lengths (a Hertz spring between nodes couples the light rotation DOFs, on a node the
    nodal mass: both are tried). A wheel that starts off the mesh (a bridge's approach) is
    thereby counted on it too."""
    m = model.mesh
    nv, nt = model.n_v, model.n_t
    Kt = m.support_stiffness(np.ones(m.n_s))
    n = nv + nt
    M = np.zeros((n, n))
    M[:nv, :nv], M[nv:, nv:] = model.M_v, m.M
    start = model.wheel_positions(0.0)
    mid = start - start[0] + m.x_start + 0.5 * m.length
    best = 0.0
    for base in (start, mid):
        for off in offsets:
            dofs, N, _ = m.weights_at(base + off * m.element_length)
            K = np.zeros((n, n))
            K[:nv, :nv], K[nv:, nv:] = model.K_v, Kt
            if not model.prescribed:
                for j in range(model.n_w):
                    e = np.zeros(n)
                    e[model.wheel_dofs[j]] = 1.0
                    np.add.at(e, nv + dofs[j], -N[j])
                    K += model.k_H[j] * np.outer(e, e)
            best = max(best, float(np.sqrt(max(_largest_eigenvalue(K, M), 0.0))))
    if np.any(m.C):
        # damping proportional to stiffness (a bridge's Rayleigh term) overdamps the highest
        # modes: their eigenvalues go far out on the negative real axis, beyond omega_max
        best = max(best, damped_spectral_radius(m.M, m.C, Kt))
    return best


def damped_spectral_radius(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> float:
    """``max |λ|`` [1/s] of ``λ² M + λ C + K = 0`` (the first-order state matrix's
    eigenvalues), the bound an explicit step needs when damping is large."""
    return float(np.max(np.abs(state_eigenvalues(M, C, K))))


def contact_stiffness(model: MeshEnsembleModel, positions: np.ndarray,
                      hertz_factor: float = 1.0, series: bool = False) -> np.ndarray:
    """The linearised contact springs (n_w,) [N/m] with the wheels at mesh coordinates
    ``positions`` (n_w,) [m]: ``k = hertz_factor * k_H``; with ``series`` and an interior
    flexibility ``g`` [m/N] under the wheels, ``k / (1 + g k)``, the two in series."""
    k = hertz_factor * np.asarray(model.k_H, dtype=float)
    if series and model.interior_flexibility:
        k = k / (1.0 + model.mesh.flexibility_at(positions) * k)
    return k


def linearised_matrices(model: MeshEnsembleModel, positions: np.ndarray,
                        hertz_factor: float = 1.0, series: bool = False
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M, C, K`` (n, n) of vehicle and track linearised about the static load with the
    wheels at mesh coordinates ``positions`` (n_w,) [m]: every support element active with
    its spring and damper, Hertz springs ``k = hertz_factor * k_H`` (none for moving
    forces). With ``series`` and an interior flexibility ``g`` under a wheel, that wheel's
    spring is ``k / (1 + g k)``, the two in series (the contact the model integrates); the
    stability bound leaves it out (the stiffer spring is the safe side)."""
    m = model.mesh
    nv, nt = model.n_v, model.n_t
    n = nv + nt
    M, C, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    M[:nv, :nv], M[nv:, nv:] = model.M_v, m.M
    C[:nv, :nv], C[nv:, nv:] = model.M_v @ model.A_C, m.support_damping()
    K[:nv, :nv], K[nv:, nv:] = model.K_v, m.support_stiffness(np.ones(m.n_s))
    if not model.prescribed:
        dofs, N, _ = m.weights_at(positions)
        k = contact_stiffness(model, positions, hertz_factor, series)
        for j in range(model.n_w):
            e = np.zeros(n)
            e[model.wheel_dofs[j]] = 1.0
            np.add.at(e, nv + dofs[j], -N[j])
            K += k[j] * np.outer(e, e)
    return M, C, K


def bound_positions(model: MeshEnsembleModel) -> list[np.ndarray]:
    """The wheel positions (n_w,) [m] at which the damped stability bound is evaluated: the
    leading wheel at mid-mesh, on a node and mid-element (a Hertz spring on a node loads the
    nodal mass, between nodes it couples the light rotation DOFs; the undamped radius rule
    of :func:`max_frequency` also looks at the start position)."""
    m = model.mesh
    start = model.wheel_positions(0.0)
    mid = start - start[0] + m.x_start + 0.5 * m.length
    return [mid + off * m.element_length for off in (0.0, 0.5)]


def step_bound(model: MeshEnsembleModel, integrator, hertz_factor: float = 1.0) -> float:
    """The stability bound [s] of ``integrator`` on the vehicle over the fixed mesh: the
    smaller of the radius rule ``limit / max_frequency`` (undamped) and the damped bound
    :func:`~taichi_rail.integrators.step_bound` of the linearised system with every damper,
    over :func:`bound_positions`, with the Hertz springs scaled by ``hertz_factor``."""
    integ = get_integrator(integrator)
    legacy = integ.limit / max_frequency(model) if hertz_factor == 1.0 else math.inf
    damped = min(damped_step_bound(*linearised_matrices(model, x, hertz_factor), integ)
                 for x in bound_positions(model))
    return min(legacy, damped)


def _largest_eigenvalue(K: np.ndarray, M: np.ndarray) -> float:
    """Largest ``λ`` of ``K φ = λ M φ`` (symmetric, M positive definite): Lanczos on the
    sparse (banded) matrices from a fixed start vector, relative tolerance 1e-10; dense for
    small systems."""
    n = K.shape[0]
    if n <= 64:
        return float(scipy.linalg.eigh(K, M, eigvals_only=True)[-1])
    # a fixed start vector: ARPACK's default is random, and dt must not change from one
    # call to the next (the same campaign gives the same numbers)
    lam = sparse_linalg.eigsh(sparse.csr_matrix(K), k=1, M=sparse.csr_matrix(M), which="LA",
                              tol=1e-10, v0=np.ones(n), return_eigenvectors=False)
    return float(lam[0])


def static_equilibrium(model: MeshEnsembleModel, xi0: np.ndarray,
                       support_scale: np.ndarray | None = None, *, tol: float = 1e-14,
                       max_iter: int = 50) -> np.ndarray:
    """Static equilibrium (R, n) [m, rad] for irregularity (and wheel defects) ``xi0`` (R, n_w)
    [m] under the wheels at ``t = 0`` and ballast factors (R, n_s).

    The track is condensed to the contact points: for each distinct row of ballast factors
    ``u = u_g + T P`` with ``u_g = K_t⁻¹ f_g`` and ``T = K_t⁻¹ S``; then per realisation a small
    Newton problem in the vehicle DOFs and the contact forces. With ``lift_off`` the active
    pads and ballast elements are those of the nominal state (static loads, ``xi = 0``), found
    by an active-set iteration for each distinct support row, so the state of a realisation
    never depends on the others of its chunk. An interior flexibility ``g`` adds ``diag(g)``
    to the condensed flexibility ``F`` (the Hertz compression is ``delta - (F + G) P``).
    """
    xi0 = np.atleast_2d(np.asarray(xi0, dtype=float))
    R, nv, m = xi0.shape[0], model.n_v, model.mesh
    scale = np.ones((R, m.n_s)) if support_scale is None else np.asarray(support_scale, float)
    layout = model.supports
    S = model.contact_matrix(0.0)
    y = np.zeros((R, model.n))
    rows, inverse = (np.unique(scale, axis=0, return_inverse=True) if m.n_s
                     else (np.zeros((1, 0)), np.zeros(R, dtype=np.int64)))
    inverse = np.asarray(inverse).reshape(-1)
    for g, full in enumerate(rows):
        members = np.flatnonzero(inverse == g)
        row, pad_row = full, None
        if layout is not None:
            b, pf = layout.split(full[None])
            row, pad_row = b[0], (pf[0] if layout.pads else None)
            if layout.offsets:  # the wheels of this group start full[-1] further along
                S = replace(model, x_lead0=model.x_lead0 + float(full[-1])).contact_matrix(0.0)

        def solve(pad_on, bal_on, row=row, pad_row=pad_row, S=S):
            lu = scipy.linalg.lu_factor(m.support_stiffness(row, pad_on, bal_on, pad_row))
            gravity = m.gravity.copy()  # a sleeper held by nothing is held at 0: no load
            gravity[m.support_dofs[~pad_on & ~(bal_on & (row > 0)), 1]] = 0.0
            return scipy.linalg.lu_solve(lu, gravity), scipy.linalg.lu_solve(lu, S)

        def compressions(state):
            u_g, T = state
            u = u_g + T @ model.static_loads
            r, z = m.support_dofs[:, 0], m.support_dofs[:, 1]
            return u[r] - u[z], u[z]

        (u_g, T), _, _ = lift_off_active_set(solve, compressions, row, m.lift_off)
        r_g, F = S.T @ u_g, S.T @ T
        if model.interior_flexibility:  # in series with the Hertz springs: F + diag(g)
            start = (replace(model, x_lead0=model.x_lead0 + float(full[-1]))
                     if layout is not None and layout.offsets else model)
            F = F + np.diag(start.local_flexibility(0.0))
        P, q = _contact_forces(model, xi0[members], r_g, F, tol, max_iter)
        y[members, :nv] = q
        y[members, nv:] = u_g + _rowwise(P[:, None, :], T[None])
    return y


def _contact_forces(model: MeshEnsembleModel, xi: np.ndarray, r_g: np.ndarray, F: np.ndarray,
                    tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """Static contact forces (R, n_w) and vehicle DOFs (R, n_v) of the condensed problem:
    ``A_K q + W P = g_v`` and ``P = law(q_w - r_g - F P - xi)``."""
    R, nv, nw = xi.shape[0], model.n_v, model.n_w
    if model.prescribed:
        return np.broadcast_to(model.static_loads, (R, nw)).copy(), np.zeros((R, nv))
    E = np.zeros((nw, nv))
    E[np.arange(nw), model.wheel_dofs] = 1.0
    n = nv + nw
    z = np.zeros((R, n))
    z[:, nv:] = model.static_loads
    active = np.ones(R, dtype=bool)
    previous = np.full(R, np.inf)
    for it in range(max_iter):
        za, xa = z[active], xi[active]
        q, P = za[:, :nv], za[:, nv:]
        # row-wise products (einsum, not BLAS): a row's result never depends on its batch
        delta = (_rowwise(q[:, None, :], E[None]) - r_g - _rowwise(P[:, None, :], F[None])
                 - xa)
        if it == 0:  # the linearised law first (exact for it): a start in contact
            k = np.broadcast_to(model.k_H, delta.shape)
            law = model.static_loads + model.k_H * (delta - model.delta_s)
        else:
            k, law = model.contact_slope(delta), model.contact_force(delta)
        res = np.concatenate([_rowwise(q[:, None, :], model.A_K[None])
                              + _rowwise(P[:, None, :], model.W[None]) - model.g_v, P - law],
                             axis=1)
        J = np.zeros((za.shape[0], n, n))
        J[:, :nv, :nv] = model.A_K
        J[:, :nv, nv:] = model.W
        J[:, nv:, :nv] = -k[:, :, None] * E[None]
        J[:, nv:, nv:] = np.eye(nw)[None] + k[:, :, None] * F[None]
        step = np.linalg.solve(J, res[..., None])[..., 0]
        z[active] = za - step
        scale = np.maximum(np.max(np.abs(za[:, :nv]), axis=1, initial=0.0), 1e-300)
        rel = np.max(np.abs(step[:, :nv]), axis=1, initial=0.0) / scale
        relP = np.max(np.abs(step[:, nv:]), axis=1) / np.max(model.static_loads)
        rel = np.maximum(rel, relP)
        done = newton_converged(rel, previous[active], tol)
        if it == 0:
            done[:] = model.linear
        previous[active] = rel
        active[np.flatnonzero(active)[done]] = False
        if not active.any():
            return z[:, nv:], z[:, :nv]
    raise ModelError("initial state", "no static equilibrium",
                     "a vehicle-track system in contact at rest (Newton did not converge)")


def _rowwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``Σ_k a[..., k] b[..., k]`` by a broadcast product and a last-axis sum: each output
    element is reduced by the same code whatever the batch size (BLAS products and einsum
    may change their blocking, hence their rounding, with the number of rows, and a chunk
    of realisations must give the same numbers as any other)."""
    return np.sum(a * b, axis=-1)


__all__ = ["BALLAST_MAX", "PAD_MAX", "RAIL_MOMENT_MAX", "MeshEnsembleModel", "SupportLayout",
           "build_mesh_model", "max_frequency", "static_equilibrium"]
