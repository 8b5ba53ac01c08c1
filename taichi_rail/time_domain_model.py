"""The one time-domain model protocol: what the engine asks of a model of either domain.

Two classes implement it (docs/architecture.md, "One model, two domains"):
:class:`~taichi_rail.co_moving_model.EnsembleModel` (co-moving tracks: rigid, discrete
masses, the FD beam) and :class:`~taichi_rail.fixed_mesh_model.MeshEnsembleModel` (fixed
meshes: ``fe-discrete``, the bridge, the track on the bridge). The kernel builder, the
implicit operators, the numpy reference, the chunks and the implicit step rule call only
these members; none of them asks which kind a model is. The heavy code stays in the two
model modules, the hooks (:mod:`taichi_rail.kernels`) and :mod:`taichi_rail.implicit`; the
methods here are the places where a model says which of it applies.

Importing this module imports neither Taichi nor the models (the names in annotations are
for type checkers only).

Units: SI throughout; displacements [m] (rotations [rad]) downward positive, forces [N],
time [s]; a state array is (R, n) with ``n = n_v + n_t`` (vehicle DOFs, then track DOFs).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from .co_moving_model import EnsembleState
    from .fixed_mesh_model import SupportLayout
    from .implicit import TrackOperators
    from .kernels.contract import TrackHook


class TimeDomainModel(Protocol):
    """A case's time-domain problem (vehicle, contact law, track), as the integrators (the
    Taichi kernel and the numpy reference), the static start and the runner use it.

    The attributes are the vehicle and contact part both kinds share; the methods below
    the accelerations are the track's part, each the one place where a kind of model
    differs.
    """

    n_v: int
    """Vehicle DOFs (0 for moving forces)."""
    n_t: int
    """Track DOFs."""
    n_w: int
    """Wheels (contact points)."""
    wheel_dofs: np.ndarray
    """State index of each wheel's displacement (n_w,) (``-1`` for moving forces)."""
    A_K: np.ndarray
    """``M_v^-1 K_v`` (n_v, n_v) [1/s²]."""
    A_C: np.ndarray
    """``M_v^-1 C_v`` (n_v, n_v) [1/s]."""
    g_v: np.ndarray
    """``M_v^-1 f_v`` (n_v,) [m/s²] (gravity and preloads)."""
    W: np.ndarray
    """``M_v^-1`` at the wheel DOFs (n_v, n_w) [1/kg]."""
    wheel_x: np.ndarray
    """Wheel positions relative to the leading wheel (n_w,) [m] (leading 0, others < 0)."""
    static_loads: np.ndarray
    """Static wheel loads P_s (n_w,) [N]."""
    k_H: np.ndarray
    """Linearised Hertz stiffness (n_w,) [N/m]."""
    delta_s: np.ndarray
    """Static Hertz compression (n_w,) [m]."""
    c_H: float
    """Hertz constant [N/m^1.5]."""
    linear: bool
    """Linearised (True) or nonlinear (False) Hertz law."""
    speed: float
    """Vehicle speed c [m/s]."""
    prescribed: bool
    """Moving forces: the contact forces are the static loads, whatever the state."""
    supports: SupportLayout | None
    """The columns of the per-realisation support array (random supports, start offsets;
    ``None``: ballast factors (R, n_s) alone, or no supports at all)."""

    @property
    def n(self) -> int:
        """State size per realisation ``n_v + n_t``."""

    @property
    def n_track_stats(self) -> int:
        """Columns of the track statistics (at least 1)."""

    @property
    def interior_flexibility(self) -> bool:
        """Whether a compliance is in series with each Hertz spring (a fixed mesh's
        interior flexibility; :meth:`local_flexibility`)."""

    # ---------------------------------------------------------------- the contact law
    def contact_force(self, delta: np.ndarray) -> np.ndarray:
        """The plain Hertz law: forces [N] for Hertz compressions ``delta`` (…, n_w) [m]."""

    def contact_slope(self, delta: np.ndarray) -> np.ndarray:
        """``dP/d delta`` [N/m] of :meth:`contact_force` at ``delta`` (…, n_w) [m]."""

    def contact_law(self, delta: np.ndarray, t: float = 0.0,
                    offset: float | np.ndarray = 0.0) -> np.ndarray:
        """Contact forces (R, n_w) [N] for geometric compressions ``delta`` (R, n_w) [m]
        with the wheels where they are at time ``t`` [s]: :meth:`contact_force`, in series
        with the interior flexibility where the model has one."""

    def local_flexibility(self, t: float = 0.0, offset: float | np.ndarray = 0.0
                          ) -> np.ndarray:
        """The interior flexibility [m/N] under each wheel at time ``t`` [s], (n_w,) (or
        (R, n_w) for a per-realisation ``offset``); zeros without one."""

    # ---------------------------------------------------------------- the equations
    def acceleration(self, y: np.ndarray, v: np.ndarray, P: np.ndarray, t: float = 0.0,
                     support_scale: np.ndarray | None = None, offset: float = 0.0
                     ) -> np.ndarray:
        """Accelerations (R, n) [m/s², rad/s²] of states ``y, v`` (R, n) under contact
        forces ``P`` (R, n_w) [N] at time ``t`` [s], with the support array
        ``support_scale`` and a moving window advanced by ``offset`` [m]."""

    def compression(self, y: np.ndarray, xi: np.ndarray, t: float = 0.0,
                    offset: float = 0.0) -> np.ndarray:
        """Geometric compressions (R, n_w) [m]: wheel minus irregularity ``xi`` (R, n_w) [m]
        minus rail, at time ``t`` [s]."""

    def rail_displacement(self, y: np.ndarray, t: float = 0.0, offset: float = 0.0
                          ) -> np.ndarray:
        """Rail displacement under each wheel (R, n_w) [m] of states (R, n) at ``t`` [s]."""

    def rail_under_wheels(self, y: np.ndarray, P: np.ndarray, t: float = 0.0,
                          offset: float | np.ndarray = 0.0) -> np.ndarray:
        """The recorded rail displacement under each wheel (R, n_w) [m] with contact forces
        ``P`` (R, n_w) [N]: :meth:`rail_displacement`, plus ``g P`` with an interior
        flexibility."""

    def track_record(self, y: np.ndarray, v: np.ndarray, t: float,
                     support_scale: np.ndarray | None = None, offset: float = 0.0
                     ) -> np.ndarray | None:
        """This step's track statistics (R, n_track_stats), or ``None`` where the track
        records none."""

    # ---------------------------------------------------------------- the moving window
    def window_offset(self, step: int, dt: float) -> float:
        """How far [m] a moving window has advanced during step ``step`` of ``dt`` [s]
        (0 without one)."""

    def shift_window(self, y: np.ndarray, v: np.ndarray, a: np.ndarray,
                     support: np.ndarray | None) -> None:
        """One advance of the moving window, in place: the track part of the state arrays
        ``y, v, a`` (R, n) and, where they shift with it, the supports ``support``."""

    # ---------------------------------------------------------------- the engine's hooks
    def track_hook_type(self) -> type[TrackHook]:
        """The :class:`~taichi_rail.kernels.contract.TrackHook` class through which the
        track enters the Taichi kernel (built as ``cls(model)``; its ``data_type`` is the
        track's argument group)."""

    def initial_state(self, xi0: np.ndarray, support: np.ndarray | None = None
                      ) -> EnsembleState:
        """The static equilibrium of R realisations, at rest: irregularity and wheel
        defects ``xi0`` (R, n_w) [m] under the wheels at ``t = 0`` and the support array
        ``support`` (R, width) (a fixed mesh's; ``None``: nominal supports)."""

    def implicit_step_limits(self, element_steps: int) -> dict[str, float]:
        """The model's own candidates [s] for the implicit accuracy step
        (:mod:`ensembles.step_rule`), by name: on a fixed mesh ``"mesh"``, the time a wheel
        takes to cross one element over ``element_steps``; none on a co-moving track."""

    def implicit_track(self, c_v: float, c_d: float) -> TrackOperators:
        """The track's part of an implicit step's constant operators
        (:mod:`taichi_rail.implicit`) for the effective matrix ``M + c_v C + c_d K``: ``c_v``
        [s], ``c_d`` [s²] the integrator's operator coefficients
        (:meth:`~taichi_rail.integrators.Integrator.operator_coefficients`; Newmark:
        ``gamma dt``, ``beta dt²``)."""
