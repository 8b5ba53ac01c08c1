"""The benchmark problem shared by Taichi and every peer: the flat wagon on discrete masses.

Flat wagon (``vehicle_preset("flat-wagon")``, 4 vehicle DOFs) on ``DiscreteMassTrack`` (one
mass under each of the 2 wheels: 6 DOFs per realisation), nonlinear Hertz contact, RK4 at
``dt = "auto"`` (0.5 x 2.785 / omega_max = 3.303e-4 s), 40 m/s, fra-fryba class 4 profiles
drawn by :class:`ensembles.sampling.ProfileSampler` (2000 terms) and interpolated with the
Catmull-Rom cubic of :func:`taichi_rail.co_moving_model.catmull_rom`, static-equilibrium start
(:meth:`taichi_rail.co_moving_model.EnsembleState.at_rest`).

Every engine returns a :class:`PeerResult` (final state and the running reductions of the
contact force over all steps), compared with the numpy reference by :func:`compare`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_rail import HertzContact, System, assemble, make_psd, vehicle_preset
from taichi_rail.co_moving_model import EnsembleModel, EnsembleState, ProfileGrid, build_model
from taichi_rail.integrators import stable_dt
from taichi_rail.records import COUNT, MAX, MIN, SUM, SUMSQ, Records
from taichi_rail.tracks import DiscreteMassTrack
from taichi_rail.vehicles import GRAVITY

SPEED = 40.0
"""Vehicle speed [m/s]."""
PSD = ("fra-fryba", 4)
"""Irregularity spectrum (name, class)."""
TERMS = 2000
"""Terms of the irregularity series."""
CASE = "flat-wagon, discrete-masses, nonlinear Hertz, RK4, 40 m/s, fra-fryba 4"


def wagon_system() -> System:
    """The benchmark :class:`~taichi_rail.system.System`."""
    return System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(), SPEED)


def wagon_model() -> tuple[EnsembleModel, float]:
    """The :class:`EnsembleModel` of :func:`wagon_system` and its RK4 step ``dt`` [s]."""
    system = wagon_system()
    return build_model(system), stable_dt(assemble(system), "rk4")


@dataclass(frozen=True)
class WagonEquations:
    """The equations of motion as a peer writes them, from the assembled matrices.

    A peer does not read the kernel's internal :class:`EnsembleModel` (its layout is the
    engine's business); it takes the public :func:`taichi_rail.assemble` matrices and writes
    ``q_v'' = g_v - A_K q_v - A_C q_v' - W P`` for the vehicle and
    ``u_j'' = g - k_j u_j - c_j u_j' + P_j / m_j`` for the track mass under wheel ``j``, with
    ``delta_j = q[wheel_dofs[j]] - q[rail_dofs[j]] - xi(x0 + c t + wheel_x[j])`` and
    ``P_j = c_H max(delta_j, 0)^1.5``.

    Attributes
    ----------
    A_K [1/s²], A_C [1/s]: ``M_v^-1 K_v``, ``M_v^-1 C_v`` (n_v, n_v). g_v [m/s²]: ``M_v^-1 f_v``
    (n_v,). W [1/kg]: ``M_v^-1[:, wheels]`` (n_v, n_w). track: rows ``[k/m (1/s²), c/m (1/s),
    1/m (1/kg), g (m/s²)]`` per track DOF (n_t, 4). wheel_dofs, rail_dofs: state index of
    each wheel and of the track mass under it (n_w,) int64. wheel_x [m] (n_w,).
    static_loads [N] (n_w,). c_H [N/m^1.5]. speed [m/s].
    """

    A_K: np.ndarray
    A_C: np.ndarray
    g_v: np.ndarray
    W: np.ndarray
    track: np.ndarray
    wheel_dofs: np.ndarray
    rail_dofs: np.ndarray
    wheel_x: np.ndarray
    static_loads: np.ndarray
    c_H: float
    speed: float

    @property
    def n_v(self) -> int:
        """Vehicle DOFs."""
        return int(self.A_K.shape[0])

    @property
    def n(self) -> int:
        """State size per realisation (vehicle + track DOFs)."""
        return int(self.A_K.shape[0] + self.track.shape[0])

    @property
    def n_w(self) -> int:
        """Wheels."""
        return int(self.W.shape[1])


def wagon_equations(system: System | None = None) -> WagonEquations:
    """:class:`WagonEquations` of ``system`` (default :func:`wagon_system`).

    Raises
    ------
    ValueError
        Unless the track is co-moving with diagonal M, C, K and one DOF under each wheel.
    """
    system = wagon_system() if system is None else system
    lin = assemble(system)
    vm, tm = lin.vehicle, lin.track
    if tm is None or any(np.count_nonzero(A - np.diag(np.diag(A))) for A in (tm.M, tm.C, tm.K)):
        raise ValueError("the peers implement co-moving tracks with diagonal M, C, K only")
    if not np.array_equal(tm.contact_matrix, np.eye(tm.n_dof)[:, tm.contact_dofs]):
        raise ValueError("the peers implement one track DOF under each wheel only")
    Minv = np.linalg.inv(vm.M)
    m = np.diag(tm.M)
    track = np.stack([np.diag(tm.K) / m, np.diag(tm.C) / m, 1.0 / m,
                      np.full(m.size, GRAVITY)], axis=1)
    nv = vm.n_dof
    return WagonEquations(
        A_K=Minv @ vm.K, A_C=Minv @ vm.C, g_v=Minv @ vm.force, W=Minv[:, vm.wheel_dofs],
        track=np.ascontiguousarray(track), wheel_dofs=np.asarray(vm.wheel_dofs, np.int64),
        rail_dofs=np.asarray(tm.contact_dofs, np.int64) + nv,
        wheel_x=np.asarray(vm.wheel_x, dtype=float),
        static_loads=np.asarray(lin.static_loads, dtype=float),
        c_H=float(system.contact.c_H), speed=float(lin.speed))


@dataclass
class WagonProblem:
    """One benchmark instance: model, step, profiles and the static-equilibrium start.

    Attributes
    ----------
    model: the case (the engine's description). eq: the same equations as the peers write
    them. dt: RK4 step [s]. profiles: one profile row per realisation [m].
    y0, v0: start displacements and velocities (R, n) [m, m/s]. force0: contact forces at
    the start (R, n_w) [N]. max_steps: steps the profile grid covers.
    """

    model: EnsembleModel
    eq: WagonEquations
    dt: float
    profiles: ProfileGrid
    y0: np.ndarray
    v0: np.ndarray
    force0: np.ndarray
    max_steps: int

    @property
    def realisations(self) -> int:
        """Number of realisations R."""
        return int(self.y0.shape[0])

    def state(self, rows: slice | None = None) -> EnsembleState:
        """A fresh copy of the start state (optionally of a slice of realisations)."""
        rows = slice(None) if rows is None else rows
        return EnsembleState(np.array(self.y0[rows], order="C"),
                             np.array(self.v0[rows], order="C"),
                             np.zeros_like(self.y0[rows], order="C"),
                             np.array(self.force0[rows], order="C"), 0)

    def subset(self, rows: slice) -> WagonProblem:
        """The same problem restricted to the realisations ``rows``."""
        prof = ProfileGrid(np.ascontiguousarray(self.profiles.values[rows]),
                           self.profiles.dx, self.profiles.x0)
        return WagonProblem(self.model, self.eq, self.dt, prof, self.y0[rows].copy(),
                            self.v0[rows].copy(), self.force0[rows].copy(), self.max_steps)

    def save(self, path: str | Path) -> None:
        """Write the per-realisation arrays to ``path`` (.npz); the model is rebuilt on load."""
        np.savez(path, values=self.profiles.values, dx=self.profiles.dx, x0=self.profiles.x0,
                 y0=self.y0, v0=self.v0, force0=self.force0, dt=self.dt,
                 max_steps=self.max_steps)

    @classmethod
    def load(cls, path: str | Path) -> WagonProblem:
        """Read a problem written by :meth:`save`."""
        model, _ = wagon_model()
        with np.load(path) as f:
            prof = ProfileGrid(np.ascontiguousarray(f["values"]), float(f["dx"]),
                               float(f["x0"]))
            return cls(model, wagon_equations(), float(f["dt"]), prof, f["y0"].copy(),
                       f["v0"].copy(), f["force0"].copy(), int(f["max_steps"]))


def make_problem(realisations: int, max_steps: int, *, seed: int = 1) -> WagonProblem:
    """Draw ``realisations`` profiles covering ``max_steps`` RK4 steps and the static start.

    Realisation ``r`` uses ``realisation_rng(seed, 0, r)`` (``ensembles.sampling``), so a
    subset of a larger problem is the same as a smaller problem with the same seed.
    """
    from ensembles.sampling import ProfileSampler

    model, dt = wagon_model()
    travel = (max_steps + 2) * dt * SPEED
    sampler = ProfileSampler.for_case(make_psd(*PSD), TERMS, model.wheel_x, travel)
    profiles = sampler.sample(seed, 0, range(realisations))
    X = np.broadcast_to(profiles.x0 + model.wheel_x, (realisations, model.n_w)).copy()
    state = EnsembleState.at_rest(model, profiles.at(X))
    return WagonProblem(model, wagon_equations(), dt, profiles, state.y, state.v, state.force,
                        int(max_steps))


@dataclass
class PeerResult:
    """What an engine returns after ``steps`` steps from the start.

    Attributes
    ----------
    y, v: final displacements and velocities (R, n) [m, m/s]. force: final contact forces
    (R, n_w) [N]. count [-], sum [N], sumsq [N²], max [N], min [N]: reductions of the
    contact force over the end of every step (``sum``/``sumsq`` of ``P - P_s``), (R, n_w).
    """

    y: np.ndarray
    v: np.ndarray
    force: np.ndarray
    count: np.ndarray
    sum: np.ndarray
    sumsq: np.ndarray
    max: np.ndarray
    min: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        """RMS of ``P - P_s`` per realisation and wheel (R, n_w) [N]."""
        return np.sqrt(self.sumsq / self.count)

    @classmethod
    def from_records(cls, state: EnsembleState, records: Records) -> PeerResult:
        """From an :class:`EnsembleState` and :class:`Records` (Taichi, numpy reference)."""
        s = records.stats
        return cls(state.y.copy(), state.v.copy(), state.force.copy(), s[..., COUNT].copy(),
                   s[..., SUM].copy(), s[..., SUMSQ].copy(), s[..., MAX].copy(),
                   s[..., MIN].copy())


def fresh_records(problem: WagonProblem) -> Records:
    """Records for every step (``record_from = 0``), no histories."""
    return Records.empty(problem.realisations, problem.model.n_w, record_from=0)


ROUND_OFF = 1e-9
"""Tolerance of a fixed-step engine against the reference: relative to the largest |value|
of each quantity (the engines differ only in the order of floating-point operations, carried
through the steps of a damped, stable system; the Taichi kernel test uses the same)."""


def compare(result: PeerResult, ref: PeerResult, *, tol: float = ROUND_OFF,
            sigma_tol: float | None = None) -> dict[str, float]:
    """Largest errors of ``result`` against ``ref``; raises ``AssertionError`` beyond ``tol``.

    ``y``, ``v``, ``force``, ``max``, ``min`` are compared relative to the largest absolute
    value of each quantity; ``sigma`` (RMS of ``P - P_s``) relative to each entry, against
    ``sigma_tol`` (default ``tol``). ``sum`` (a sum of +-dP that cancels) is compared to
    ``sqrt(count * sumsq)``, the scale of ``sum |dP|``. Returns the errors by name.
    """
    sigma_tol = tol if sigma_tol is None else sigma_tol
    err = {}
    for name in ("y", "v", "force", "max", "min"):
        a, b = getattr(result, name), getattr(ref, name)
        err[name] = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
    err["sum"] = float(np.max(np.abs(result.sum - ref.sum)
                              / np.sqrt(ref.count * ref.sumsq)))
    err["sigma"] = float(np.max(np.abs(result.sigma / ref.sigma - 1.0)))
    bad = {k: e for k, e in err.items() if not e <= (sigma_tol if k == "sigma" else tol)}
    if bad or not np.array_equal(result.count, ref.count):
        raise AssertionError(f"engine differs from the numpy reference: {bad} "
                             f"(tolerance {tol:g}, sigma {sigma_tol:g}; counts equal: "
                             f"{np.array_equal(result.count, ref.count)})")
    return err
