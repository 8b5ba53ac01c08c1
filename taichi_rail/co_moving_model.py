"""The time-domain problem of a vehicle on a co-moving track and its static-equilibrium initial
state (docs/model.md §7); the fixed meshes' is :mod:`taichi_rail.fixed_mesh_model`.

:func:`build_model` turns a :class:`~taichi_rail.system.System` into the arrays that both the
Taichi kernel and the numpy reference integrate; :func:`static_equilibrium` gives every
realisation's starting displacements.

State layout (shape ``(n,)`` per realisation, ``n = n_v + n_t``): the vehicle DOFs
(``VehicleModel`` order) followed by the track DOFs; downward positive, measured from the
unloaded state with gravity acting, [m] or [rad]. The equations are

* vehicle: ``q_v'' = g_v - A_K q_v - A_C q_v' - W P`` with ``A_K = M_v^-1 K_v``,
  ``A_C = M_v^-1 C_v``, ``g_v = M_v^-1 f_v`` (gravity and preloads) and ``W = M_v^-1[:, wheels]``
  (a contact force pushes its wheel up);
* track (any co-moving track with a diagonal (lumped) mass matrix and banded C, K):
  ``u'' = g_t - B_K u - B_C u' + M_t^-1 S P`` with ``B_K = M_t^-1 K_t``, ``B_C = M_t^-1 C_t``
  (banded, bandwidth ``band``; **not** symmetric for the convected beam) and ``g_t`` the
  track's own weight per unit mass;
* contact: ``delta_j = q_w,j - u_r,j - xi(X_j)`` with the rail displacement
  ``u_r,j = S[:, j] @ u`` (at most two nonzeros per wheel: a node, or linear interpolation
  between two nodes), ``P_j`` from the Hertz law, wheel ``j`` at profile coordinate
  ``X_j(t) = x0 + c t + wheel_x[j]`` [m].

One representation covers every co-moving track: ``rigid`` (``n_t = 0``), ``discrete-masses``
(bandwidth 0, one DOF per wheel, weight 1) and ``beam-fd`` (bandwidth 2, 201 nodes, a wheel
between two nodes gets two weights).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .band_storage import bandwidth, to_band
from .contact import static_compression
from .errors import ModelError
from .system import LinearSystem, System, assemble
from .vehicles import GRAVITY

if TYPE_CHECKING:
    from .implicit import TrackOperators
    from .kernels.contract import TrackHook

ROUNDOFF_FLOOR = 1e-11
"""Relative Newton step below which a step that no longer shrinks is taken as converged (the
static solve's round-off floor, ``cond(J) eps``)."""

MAX_BAND = 8
"""Largest track bandwidth (number of off-diagonals on each side) the integrators accept."""


@dataclass(frozen=True)
class EnsembleModel:
    """Everything the integrators need about a case except the per-realisation arrays: the
    co-moving tracks' :class:`~taichi_rail.time_domain_model.TimeDomainModel`.

    Attributes
    ----------
    n_v, n_t, n_w: vehicle DOFs, track DOFs, wheels.
    wheel_dofs: state index of each wheel's displacement, (n_w,) int.
    contact_dofs: state index of the first track DOF under each wheel, or -1 (rigid), (n_w,).
    A_K [1/s²], A_C [1/s]: ``M_v^-1 K_v`` and ``M_v^-1 C_v``, (n_v, n_v).
    g_v: ``M_v^-1 f_v`` [m/s²], (n_v,). W: ``M_v^-1`` at the wheel DOFs [1/kg], (n_v, n_w).
    band: track bandwidth b (0: discrete masses, 2: FD beam).
    track_K [1/s²], track_C [1/s]: ``M_t^-1 K_t`` and ``M_t^-1 C_t`` in banded storage
        (n_t, 2b + 1): entry ``[i, b + k - i]`` multiplies DOF ``k`` in the row of DOF ``i``.
    track_g: the track's own-weight acceleration ``M_t^-1 f_g`` [m/s²], (n_t,).
    contact_index: state indices of the (at most two) track DOFs under each wheel, (n_w, 2)
        int; -1 for a rigid track; an unused second slot repeats the first with weight 0.
    contact_weight: their weights ``S[i, j]`` [-], (n_w, 2): ``u_r,j = Σ_s w_js y[i_js]``.
    contact_load: ``S[i, j] / m_i`` [1/kg], (n_w, 2): the acceleration of DOF ``i_js`` per
        newton of contact force ``P_j`` (consistent load with the same weights).
    wheel_x: wheel positions [m] (leading 0, others negative), (n_w,).
    static_loads: P_s [N], (n_w,). k_H: linearised Hertz stiffness [N/m], (n_w,).
    delta_s: static Hertz compression [m], (n_w,). c_H: Hertz constant [N/m^1.5].
    linear: linearised (True) or nonlinear (False) Hertz law. speed: c [m/s].
    prescribed: moving forces (``n_v = 0``, ``wheel_dofs`` all ``-1``): the contact forces
        are ``static_loads`` whatever the state and the profile.
    """

    n_v: int
    n_t: int
    n_w: int
    wheel_dofs: np.ndarray
    contact_dofs: np.ndarray
    A_K: np.ndarray
    A_C: np.ndarray
    g_v: np.ndarray
    W: np.ndarray
    band: int
    track_K: np.ndarray
    track_C: np.ndarray
    track_g: np.ndarray
    contact_index: np.ndarray
    contact_weight: np.ndarray
    contact_load: np.ndarray
    wheel_x: np.ndarray
    static_loads: np.ndarray
    k_H: np.ndarray
    delta_s: np.ndarray
    c_H: float
    linear: bool
    speed: float
    prescribed: bool = False

    supports: ClassVar[None] = None
    """No support array: co-moving tracks have no per-realisation supports
    (:class:`~taichi_rail.time_domain_model.TimeDomainModel`)."""
    interior_flexibility: ClassVar[bool] = False
    """No compliance in series with the Hertz springs."""

    @property
    def n(self) -> int:
        """State size per realisation ``n_v + n_t``."""
        return self.n_v + self.n_t

    def contact_force(self, delta: np.ndarray) -> np.ndarray:
        """Hertz force [N] for compressions ``delta`` [m] of shape (..., n_w)."""
        return hertz_force(self, delta)

    def contact_slope(self, delta: np.ndarray) -> np.ndarray:
        """``dP/d delta`` [N/m] at ``delta`` [m], (..., n_w)."""
        return hertz_slope(self, delta)

    def track_acceleration(self, y: np.ndarray, v: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Track accelerations (R, n_t) [m/s²] for states ``y, v`` (R, n) and forces (R, n_w)
        [N]: ``g_t - Σ_q (B_K[:, q] u_(i-b+q) + B_C[:, q] u'_(i-b+q))`` summed over the bands
        in order, then the contact loads wheel by wheel (the kernel's order)."""
        nv, nt, b = self.n_v, self.n_t, self.band
        yt, vt = y[:, nv:], v[:, nv:]
        a = np.broadcast_to(self.track_g, (y.shape[0], nt)).copy()
        for q in range(2 * b + 1):
            # rows whose neighbour i - b + q exists; the others have a zero coefficient (the
            # kernel subtracts 0 there, which leaves the value unchanged)
            off = q - b
            i0, i1 = max(0, -off), min(nt, nt - off)
            a[:, i0:i1] -= (self.track_K[i0:i1, q] * yt[:, i0 + off:i1 + off]
                            + self.track_C[i0:i1, q] * vt[:, i0 + off:i1 + off])
        for j in range(self.n_w):
            for s in range(2):
                i = self.contact_index[j, s]
                if i >= 0:
                    a[:, i - nv] += self.contact_load[j, s] * P[:, j]
        return a

    n_track_stats = 1
    """Columns of the track statistics (none are recorded for co-moving tracks)."""

    def acceleration(self, y: np.ndarray, v: np.ndarray, P: np.ndarray, t: float = 0.0,
                     support_scale: np.ndarray | None = None, offset: float = 0.0
                     ) -> np.ndarray:
        """Accelerations (R, n) [m/s², rad/s²] for states ``y, v`` (R, n) and forces (R, n_w)
        (``t``, ``support_scale`` and ``offset``: unused, the interface of fixed-mesh
        tracks)."""
        nv = self.n_v
        a = np.empty_like(y)
        a[:, :nv] = (self.g_v - y[:, :nv] @ self.A_K.T - v[:, :nv] @ self.A_C.T
                     - P @ self.W.T)
        if self.n_t:
            a[:, nv:] = self.track_acceleration(y, v, P)
        return a

    def rail_displacement(self, y: np.ndarray, t: float = 0.0, offset: float = 0.0
                          ) -> np.ndarray:
        """Rail displacement under each wheel ``S^T u`` (R, n_w) [m] for states (R, n)."""
        if self.n_t == 0:
            return np.zeros((y.shape[0], self.n_w))
        u = y[:, self.contact_index]  # (R, n_w, 2)
        return self.contact_weight[:, 0] * u[..., 0] + self.contact_weight[:, 1] * u[..., 1]

    def compression(self, y: np.ndarray, xi: np.ndarray, t: float = 0.0,
                    offset: float = 0.0) -> np.ndarray:
        """Hertz compressions (R, n_w) [m] for states (R, n) and irregularity (R, n_w) [m]
        (moving forces: no wheel DOFs, the wheel term is 0)."""
        qw = y[:, self.wheel_dofs] if self.n_v else np.zeros_like(xi)
        return qw - xi - self.rail_displacement(y)

    def window_offset(self, step: int, dt: float) -> float:
        """Co-moving tracks have no moving window: 0 [m]."""
        return 0.0

    def track_record(self, y: np.ndarray, v: np.ndarray, t: float,
                     support_scale: np.ndarray | None = None, offset: float = 0.0) -> None:
        """No track statistics for co-moving tracks (the rail displacement is per wheel)."""
        return None

    def contact_gradient(self) -> np.ndarray:
        """``d delta / d y`` (n_w, n): +1 at each wheel DOF (none for moving forces),
        ``-S^T`` at the track DOFs."""
        E = np.zeros((self.n_w, self.n))
        if self.n_v:
            E[np.arange(self.n_w), self.wheel_dofs] = 1.0
        for j in range(self.n_w):
            for s in range(2):
                i = self.contact_index[j, s]
                if i >= 0:
                    E[j, i] -= self.contact_weight[j, s]
        return E

    # the time-domain model protocol's track part (taichi_rail.time_domain_model;
    # docs/architecture.md, "One model, two domains")
    def contact_law(self, delta: np.ndarray, t: float = 0.0,
                    offset: float | np.ndarray = 0.0) -> np.ndarray:
        """Contact forces (R, n_w) [N] for compressions ``delta`` (R, n_w) [m]: the plain
        Hertz law (nothing in series with it on a co-moving track)."""
        return self.contact_force(delta)

    def local_flexibility(self, t: float = 0.0, offset: float | np.ndarray = 0.0
                          ) -> np.ndarray:
        """No interior flexibility: zeros (n_w,) [m/N]."""
        return np.zeros(self.n_w)

    def rail_under_wheels(self, y: np.ndarray, P: np.ndarray, t: float = 0.0,
                          offset: float | np.ndarray = 0.0) -> np.ndarray:
        """The recorded rail displacement (R, n_w) [m]: :meth:`rail_displacement`."""
        return self.rail_displacement(y, t, offset)

    def shift_window(self, y: np.ndarray, v: np.ndarray, a: np.ndarray,
                     support: np.ndarray | None) -> None:
        """No moving window (:meth:`window_offset` is always 0): never shifts."""
        return None

    def track_hook_type(self) -> type[TrackHook]:
        """The kernel's hook of every co-moving track,
        :class:`~taichi_rail.kernels.co_moving_hook.BandedTrackHook`."""
        from .kernels.co_moving_hook import BandedTrackHook

        return BandedTrackHook

    def initial_state(self, xi0: np.ndarray, support: np.ndarray | None = None
                      ) -> EnsembleState:
        """Static equilibrium at rest for start irregularities ``xi0`` (R, n_w) [m]
        (:meth:`EnsembleState.at_rest`; ``support``: unused, no supports)."""
        return EnsembleState.at_rest(self, xi0)

    def implicit_step_limits(self, element_steps: int) -> dict[str, float]:
        """No element to cross on a co-moving track: no candidate."""
        return {}

    def implicit_track(self, c_v: float, c_d: float) -> TrackOperators:
        """The banded track operators of the effective matrix ``M + c_v C + c_d K`` (the
        integrator's operator coefficients ``c_v`` [s], ``c_d`` [s²];
        :func:`~taichi_rail.implicit.banded_track_operators`)."""
        from .implicit import banded_track_operators

        return banded_track_operators(self, c_v, c_d)


def newton_converged(rel: np.ndarray, previous: np.ndarray, tol: float) -> np.ndarray:
    """Which Newton iterations (R,) have converged, from their relative steps ``rel`` and
    those of the iteration before: below ``tol``, or at the round-off floor of the solve
    (below :data:`ROUNDOFF_FLOOR` and no longer halving: a large track has cond(J) ~ 1e7, so
    steps stall near 1e-14 instead of shrinking quadratically)."""
    return (rel <= tol) | ((rel <= ROUNDOFF_FLOOR) & (rel >= 0.5 * previous))


def hertz_force(model, delta: np.ndarray) -> np.ndarray:
    """The contact law of ``model`` (``linear``, ``static_loads``, ``k_H``, ``delta_s``,
    ``c_H``; moving forces with ``prescribed``: the loads) at compressions ``delta``
    (..., n_w) [m] -> forces [N]; the one definition both kinds of model use."""
    if model.prescribed:
        return np.broadcast_to(model.static_loads, np.shape(delta)).copy()
    if model.linear:
        return model.static_loads + model.k_H * (delta - model.delta_s)
    d = np.maximum(delta, 0.0)
    return model.c_H * d * np.sqrt(d)


def hertz_slope(model, delta: np.ndarray) -> np.ndarray:
    """``dP/d delta`` [N/m] of :func:`hertz_force` (0 for prescribed forces)."""
    if model.prescribed:
        return np.zeros(np.shape(delta))
    if model.linear:
        return np.broadcast_to(model.k_H, np.shape(delta)).copy()
    return 1.5 * model.c_H * np.sqrt(np.maximum(delta, 0.0))


def vehicle_arrays(vm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A_K = M_v⁻¹ K_v, A_C = M_v⁻¹ C_v, g_v = M_v⁻¹ f_v, W = M_v⁻¹[:, wheels])`` of a
    :class:`~taichi_rail.vehicles.VehicleModel`: the vehicle side of both kinds of model."""
    Minv = np.linalg.inv(vm.M)
    return Minv @ vm.K, Minv @ vm.C, Minv @ vm.force, Minv[:, vm.wheel_dofs]


def track_gravity_load(system: System) -> np.ndarray | None:
    """The co-moving track's own-weight load [N] per DOF (n_t,), or ``None`` for ``M_t g``
    (:meth:`~taichi_rail.tracks.base.TrackModel.gravity_load`)."""
    return system.track.gravity_load()


def build_model(system: System | LinearSystem, *, linear: bool | None = None,
                c_H: float | None = None, track_gravity: np.ndarray | None = None
                ) -> EnsembleModel:
    """The :class:`EnsembleModel` of ``system`` (its contact law and speed).

    ``linear``/``c_H`` are needed only when a :class:`LinearSystem` is given;
    ``track_gravity`` [N], (n_t,), is the track's own-weight load (default: from the track
    model, :func:`track_gravity_load`, else ``M_t g`` per DOF).

    Raises
    ------
    ModelError
        If the track has no co-moving matrices, or its mass matrix is not diagonal, its
        bandwidth exceeds :data:`MAX_BAND`, or a wheel touches more than two track DOFs.
    """
    if isinstance(system, System):
        lin = assemble(system)
        linear, c_H = system.contact.linear, system.contact.c_H
        if track_gravity is None:
            track_gravity = track_gravity_load(system)
    else:
        lin = system
        if linear is None or c_H is None:
            raise ValueError("build_model(LinearSystem) needs linear= and c_H=")
    vm, tm = lin.vehicle, lin.track
    name = system.track.model if isinstance(system, System) else "track"
    if tm is None:
        raise ModelError("track.model", name,
                         "a track with co-moving matrices (rigid, discrete-masses, beam-fd) "
                         "for the co-moving time-domain model (fixed meshes: "
                         "fixed_mesh_model.build_mesh_model)")
    nv, nt, nw = vm.n_dof, tm.n_dof, lin.n_wheels
    S = tm.contact_matrix
    nnz = np.count_nonzero(S, axis=0) if nt else np.zeros(nw, dtype=int)
    band = bandwidth(tm.C, tm.K) if nt else 0
    if nt and (np.count_nonzero(tm.M - np.diag(np.diag(tm.M))) or band > MAX_BAND
               or np.any(nnz > 2) or np.any(nnz == 0)):
        raise ModelError("track.model", name,
                         "a co-moving track with a diagonal (lumped) mass matrix, banded C "
                         f"and K (bandwidth <= {MAX_BAND}) and one or two track DOFs under "
                         "each wheel (the time-domain kernels of this version)")
    if nv:
        A_K, A_C, g_v, W = vehicle_arrays(vm)
    else:  # moving forces: no vehicle DOFs
        A_K = A_C = np.zeros((0, 0))
        g_v, W = np.zeros(0), np.zeros((0, nw))
    cidx = np.full((nw, 2), -1, dtype=np.int64)
    cw = np.zeros((nw, 2))
    cl = np.zeros((nw, 2))
    if nt:
        m = np.diag(tm.M)
        for j in range(nw):
            rows = np.flatnonzero(S[:, j])
            rows = np.concatenate([rows, rows[:1]])[:2]  # pad with the first, weight 0
            cidx[j] = rows + nv
            cw[j, :len(np.flatnonzero(S[:, j]))] = S[np.flatnonzero(S[:, j]), j]
            cl[j] = cw[j] / m[rows]
        f_g = (np.asarray(track_gravity, dtype=float) if track_gravity is not None
               else m * GRAVITY)
        track_K, track_C, track_g = (to_band(tm.K / m[:, None], band),
                                     to_band(tm.C / m[:, None], band), f_g / m)
    else:
        track_K = track_C = np.zeros((0, 1))
        track_g = np.zeros(0)
    cd = np.asarray(tm.contact_dofs, dtype=np.int64)
    return EnsembleModel(
        n_v=nv, n_t=nt, n_w=nw, wheel_dofs=np.asarray(vm.wheel_dofs, dtype=np.int64),
        contact_dofs=np.where(cd >= 0, cd + nv, -1), A_K=A_K, A_C=A_C,
        g_v=g_v, W=W, band=band, track_K=track_K,
        track_C=track_C, track_g=track_g, contact_index=cidx, contact_weight=cw,
        contact_load=cl, wheel_x=np.asarray(vm.wheel_x, dtype=float),
        static_loads=np.asarray(lin.static_loads), k_H=np.asarray(lin.k_H, dtype=float),
        delta_s=np.asarray(static_compression(lin.static_loads, c_H), dtype=float),
        c_H=float(c_H), linear=bool(linear), speed=float(lin.speed),
        prescribed=bool(lin.prescribed))


def static_equilibrium(model: EnsembleModel, xi0: np.ndarray, *, tol: float = 1e-14,
                       max_iter: int = 50) -> np.ndarray:
    """Static equilibrium displacements (R, n) [m, rad] for irregularity ``xi0`` (R, n_w) [m]
    under each wheel at the start.

    Gravity, preloads and the track's own weight act; the Hertz law is the model's (nonlinear
    or linearised). Newton's method on the zero-acceleration condition, started from the
    solution with the linearised law (exact for that law); stops when the update is below
    ``tol`` times the largest displacement, or below :data:`ROUNDOFF_FLOOR` times it and no
    longer shrinking (round-off).

    Moving forces (``model.prescribed``): the track under the loads, ``L y = -(a0 + B P)``,
    the same for every realisation (the profile does not enter); ``(R, 0)`` on a rigid
    track.

    Raises
    ------
    ModelError
        If the iteration does not converge (e.g. a wheel would lose contact at rest).
    """
    xi0 = np.atleast_2d(np.asarray(xi0, dtype=float))
    R, n, nw = xi0.shape[0], model.n, model.n_w
    E = model.contact_gradient()  # d delta / d y, (n_w, n)
    zero = np.zeros((1, n))
    # Linear part of the acceleration a = a0 + L y + B P (velocities zero); the acceleration
    # is computed row by row, so one batched call per unit vector set gives the columns.
    a0 = model.acceleration(zero, zero, np.zeros((1, nw)))[0]
    L = (model.acceleration(np.eye(n), np.zeros((n, n)), np.zeros((n, nw))) - a0).T
    B = (model.acceleration(np.zeros((nw, n)), np.zeros((nw, n)), np.eye(nw)) - a0).T
    if model.prescribed:
        if n == 0:
            return np.zeros((R, 0))
        y1 = np.linalg.solve(L, -(a0 + B @ model.static_loads))
        return np.repeat(y1[None, :], R, axis=0)
    # Linearised law: a0 + L y + B (P_s + k_H (E y - xi - delta_s)) = 0.
    J = L + B @ (model.k_H[:, None] * E)
    rhs = -(a0 + B @ model.static_loads)[None, :] + np.einsum(
        "ij,rj->ri", B, model.k_H * (xi0 + model.delta_s))
    # batched solves (one LAPACK call per realisation): a row's result never depends on
    # the other rows of the batch, so the chunk size cannot change it
    y = np.linalg.solve(np.broadcast_to(J, (R, n, n)), rhs[..., None])[..., 0]
    if model.linear:
        return y
    active = np.ones(R, dtype=bool)  # per-row convergence, for the same reason
    previous = np.full(R, np.inf)
    for _ in range(max_iter):
        ya, xa = y[active], xi0[active]
        delta = np.einsum("jk,rk->rj", E, ya) - xa
        res = a0 + np.einsum("ik,rk->ri", L, ya) + np.einsum("ij,rj->ri", B,
                                                               model.contact_force(delta))
        Jr = L[None] + np.einsum("ij,rj,jk->rik", B, model.contact_slope(delta), E)
        step = np.linalg.solve(Jr, res[..., None])[..., 0]
        y[active] = ya - step
        rel = np.max(np.abs(step), axis=1) / np.maximum(np.max(np.abs(ya), axis=1), 1e-300)
        done = newton_converged(rel, previous[active], tol)
        previous[active] = rel
        active[np.flatnonzero(active)[done]] = False
        if not active.any():
            return y
    raise ModelError("initial state", "no static equilibrium",
                     "a vehicle-track system in contact at rest (Newton did not converge in "
                     f"{max_iter} iterations: its last update was {np.max(previous):.2g} of "
                     f"the largest displacement, above the round-off floor "
                     f"{ROUNDOFF_FLOOR:g}: a wheel that loses contact at rest, or a track "
                     "too ill-conditioned for f64, e.g. too fine a mesh)")


@dataclass
class EnsembleState:
    """State of R realisations (mutable; the integrators update it in place).

    Attributes
    ----------
    y: displacements (R, n) [m, rad]. v: velocities (R, n) [m/s, rad/s].
    a_prev: accelerations of the previous step (R, n) (Zhai only) [m/s², rad/s²].
    force: contact forces at the current state (R, n_w) [N]. Carried from one call of an
        integrator to the next so that a segment boundary recomputes nothing: segmented
        runs are bitwise identical to one long run.
    step: number of steps taken so far (the global step index of the next step).
    support: per-realisation ballast factors (R, n_s) of a fixed-mesh track (hung sleepers:
        0), constant in time; with random supports the array of the model's
        :class:`~taichi_rail.fixed_mesh_model.SupportLayout` (pad factors too; on a moving window
        shifted with the mesh); ``None``: all ones.
    """

    y: np.ndarray
    v: np.ndarray
    a_prev: np.ndarray
    force: np.ndarray
    step: int = 0
    support: np.ndarray | None = None

    @classmethod
    def at_rest(cls, model: EnsembleModel, xi0: np.ndarray) -> EnsembleState:
        """Static equilibrium for start irregularities ``xi0`` (R, n_w) [m], zero velocity."""
        y = np.ascontiguousarray(static_equilibrium(model, xi0))
        force = np.ascontiguousarray(model.contact_force(model.compression(y, xi0)))
        return cls(y=y, v=np.zeros_like(y), a_prev=np.zeros_like(y), force=force, step=0)

    def copy(self) -> EnsembleState:
        """An independent copy."""
        return EnsembleState(self.y.copy(), self.v.copy(), self.a_prev.copy(),
                             self.force.copy(), self.step,
                             None if self.support is None else self.support.copy())


@dataclass(frozen=True)
class ProfileGrid:
    """Irregularity profiles on a uniform grid, one row per realisation.

    ``values[r, k]`` is ``xi`` [m] at profile coordinate ``k * dx``; the leading wheel starts at
    coordinate ``x0`` and wheel ``j`` is at ``x0 + c t + wheel_x[j]``. The integrators
    interpolate with Catmull-Rom cubics (C¹, exact for quadratics), which needs one grid point
    behind and two ahead of each wheel: ``x0 + wheel_x.min() >= dx`` and the grid must reach
    two points past the leading wheel's end position.

    Attributes
    ----------
    values: (R, n_points) [m], C-contiguous float64. dx: grid step [m]. x0: start [m].
    flat_phase: wheel flats (excitation of single wheels, docs/model.md §6): rolled distance [m] at
        which each wheel's first impact begins, (R, n_w), or ``None`` (no flats).
    flat_shape: per wheel (n_w, 5) ``(L [m], d [m], period [m], shape code, r [m])``
        (:data:`~taichi_rail.defects.FLAT_COLUMNS`; code 0 worn, 1 new), or (n_w, 3)
        ``(L, d, 2π r)`` for worn flats; a row of zeros: no flat on that wheel.
    """

    values: np.ndarray
    dx: float
    x0: float
    flat_phase: np.ndarray | None = None
    flat_shape: np.ndarray | None = None

    def flat_wheels(self, n_w: int) -> tuple[bool, ...]:
        """Which wheels carry a flat (compile-time for the kernel)."""
        if self.flat_shape is None:
            return (False,) * n_w
        return tuple(bool(v) for v in self.flat_shape[:, 0] > 0)

    @property
    def new_flats(self) -> bool:
        """Whether any wheel has a new (chord) flat (compile-time for the kernel)."""
        from .defects import FLAT_SHAPE_CODES, flat_rows

        if self.flat_shape is None:
            return False
        rows = flat_rows(self.flat_shape)
        return bool(np.any((rows[:, 0] > 0) & (rows[:, 3] == FLAT_SHAPE_CODES["new"])))

    def flat_arrays(self, R: int, n_w: int) -> tuple[np.ndarray, np.ndarray]:
        """``(phase (R, n_w), shape (n_w, 5))`` for the kernel (zeros without flats)."""
        from .defects import FLAT_COLUMNS, flat_rows

        if self.flat_shape is None:
            return np.zeros((R, n_w)), np.zeros((n_w, FLAT_COLUMNS))
        return (np.ascontiguousarray(self.flat_phase, dtype=np.float64),
                flat_rows(self.flat_shape))

    def flat_depth(self, distance: float) -> np.ndarray | float:
        """Radius reductions (R, n_w) [m] of the wheel flats after rolling ``distance`` [m]
        (0 without flats; numpy path, :func:`~taichi_rail.defects.flat_depth_of_rows`)."""
        if self.flat_shape is None:
            return 0.0
        from .defects import flat_depth_of_rows

        return flat_depth_of_rows(distance, self.flat_shape, self.flat_phase)

    def check_covers(self, model: EnsembleModel, t_end: float) -> None:
        """Raise ``ValueError`` unless every wheel's stencil stays on the grid up to time
        ``t_end`` [s] (the integrators clamp indices, which would silently freeze xi)."""
        first = (self.x0 + float(np.min(model.wheel_x))) / self.dx
        last = (self.x0 + model.speed * t_end + float(np.max(model.wheel_x))) / self.dx
        n = self.values.shape[1]
        if n < 4 or first < 1.0 or last >= n - 2:
            raise ValueError(
                f"profile grid of {n} points x {self.dx:g} m starting the leading wheel at "
                f"{self.x0:g} m does not cover the wheels up to t = {t_end:g} s (needs grid "
                f"index {first:.1f} >= 1 and {last:.1f} < {n - 2})")

    def at(self, X: np.ndarray) -> np.ndarray:
        """Interpolated ``xi`` [m] at coordinates ``X`` (R, n_w) [m] (numpy path)."""
        return catmull_rom(self.values, X * (1.0 / self.dx))


def catmull_rom(values: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Catmull-Rom interpolation of rows ``values`` (R, n) at fractional indices ``s`` (R, m).

    Indices are clamped to ``[1, n - 3]`` (the integrators' grids always cover the wheels).
    """
    n = values.shape[1]
    i = np.clip(np.floor(s).astype(np.int64), 1, n - 3)
    f = s - i
    p0 = np.take_along_axis(values, i - 1, axis=1)
    p1 = np.take_along_axis(values, i, axis=1)
    p2 = np.take_along_axis(values, i + 1, axis=1)
    p3 = np.take_along_axis(values, i + 2, axis=1)
    return p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                            + f * (3.0 * (p1 - p2) + p3 - p0)))
