"""A vehicle-track system and its linearised assembly, shared by both domains.

:class:`System` = train + track + contact law + speed. :func:`assemble` gives the pieces
the time-domain kernels and the frequency domain both use: the vehicle matrices and static
wheel loads, the track matrices (co-moving tracks), the linearised Hertz stiffness per
wheel, the excitation delays, and for co-moving tracks the monolithic linearised system.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact import HertzContact
from .errors import check_positive
from .tracks.base import TrackMatrices, TrackModel
from .vehicles import MovingForces, Train, Vehicle, VehicleModel, assemble_train


@dataclass(frozen=True)
class System:
    """A vehicle (or train) running at constant speed on a track.

    Attributes
    ----------
    train: the vehicles, or :class:`~taichi_rail.vehicles.MovingForces` (no vehicle DOFs;
        any track). track: the track model. contact: the Hertz law.
    speed: vehicle speed c [m/s] (> 0).
    """

    train: Train | MovingForces
    track: TrackModel
    contact: HertzContact
    speed: float

    def __post_init__(self) -> None:
        if isinstance(self.train, Vehicle):
            object.__setattr__(self, "train", Train((self.train,)))
        check_positive("run.speed", self.speed, "m/s")


@dataclass(frozen=True)
class LinearSystem:
    """Assembled linear(ised) pieces of a :class:`System`.

    Attributes
    ----------
    vehicle: vehicle matrices and wheel table (:class:`VehicleModel`).
    track: track matrices for co-moving tracks, else ``None``.
    k_H: linearised Hertz stiffness per wheel [N/m], shape (n_w,).
    static_loads: static contact force per wheel [N], shape (n_w,).
    delays: excitation delay of each wheel behind the leading wheel ``(x_1 - x_j)/c`` [s].
    speed: [m/s].
    prescribed: moving forces: no vehicle DOFs, the contact forces are the loads
        (``static_loads``) and no Hertz spring couples the track to anything (``k_H`` is
        that of the loads, unused).
    """

    vehicle: VehicleModel
    track: TrackMatrices | None
    k_H: np.ndarray
    static_loads: np.ndarray
    delays: np.ndarray
    speed: float
    prescribed: bool = False

    @property
    def n_wheels(self) -> int:
        """Number of contact points."""
        return self.k_H.size

    def monolithic(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """The whole linearised system for co-moving tracks.

        DOFs are the vehicle DOFs followed by the track DOFs. With ``xi_j`` the irregularity
        under wheel ``j`` the equations are ``M q'' + C q' + K q = B (k_H * xi)``, and the
        dynamic contact force is ``P_j - P_s,j = k_H,j (z_w,j - u_j - xi_j)`` with ``u_j`` the
        rail displacement under wheel ``j`` (``S[:, j] @ u``, :attr:`TrackMatrices.contact_matrix`).
        Moving forces (``prescribed``): the track alone, no Hertz springs; ``B`` holds the
        columns ``-S`` that would carry a contact force (the irregularity drives nothing).

        Returns
        -------
        M, C, K: (n, n). B: input matrix (n, n_w): +1 on each wheel DOF, -1 on its rail DOF.
        labels: DOF labels.
        """
        if self.track is None:
            raise ValueError("monolithic() needs a track with co-moving DOFs")
        v, t = self.vehicle, self.track
        nv, nt, nw = v.n_dof, t.n_dof, self.n_wheels
        n = nv + nt
        M = np.zeros((n, n))
        C = np.zeros((n, n))
        K = np.zeros((n, n))
        M[:nv, :nv], C[:nv, :nv], K[:nv, :nv] = v.M, v.C, v.K
        M[nv:, nv:], C[nv:, nv:], K[nv:, nv:] = t.M, t.C, t.K
        B = np.zeros((n, nw))
        S = t.contact_matrix
        for j in range(nw):
            e = np.zeros(n)
            if v.wheel_dofs[j] >= 0:
                e[v.wheel_dofs[j]] = 1.0
            e[nv:] = -S[:, j]
            if not self.prescribed:
                K += self.k_H[j] * np.outer(e, e)
            B[:, j] = e
        return M, C, K, B, v.dof_labels + tuple(f"track:{s}" for s in t.dof_labels)


def assemble_vehicle_part(system: System
                          ) -> tuple[VehicleModel | None, np.ndarray, np.ndarray, bool]:
    """``(vehicle matrices or None, k_H (n_w,) [N/m], static loads (n_w,) [N], prescribed)``:
    the vehicle side of ``system`` for any track; moving forces have no matrices and
    ``prescribed = True`` (their contact forces are the loads)."""
    if isinstance(system.train, MovingForces):
        loads = system.train.static_loads
        return None, np.asarray(system.contact.stiffness(loads), dtype=float), loads, True
    vm = assemble_train(system.train)
    k_H = np.asarray(system.contact.stiffness(vm.static_loads), dtype=float)
    return vm, k_H, vm.static_loads, False


def wheel_positions(system: System) -> np.ndarray:
    """The wheel positions along the train [m] (n_w,): the leading wheel at 0, the others
    behind it (negative); a moving-force group's force positions."""
    vm, _, _, prescribed = assemble_vehicle_part(system)
    return np.asarray(system.train.wheel_x if prescribed else vm.wheel_x, dtype=float)


def assemble(system: System) -> LinearSystem:
    """Assemble the linear(ised) pieces of ``system`` (see :class:`LinearSystem`).

    Moving forces (:class:`~taichi_rail.vehicles.MovingForces`) give a vehicle without DOFs
    (:meth:`~taichi_rail.vehicles.MovingForces.vehicle_model`) and ``prescribed = True``.
    """
    prescribed = isinstance(system.train, MovingForces)
    vm = system.train.vehicle_model() if prescribed else assemble_train(system.train)
    track = (system.track.matrices(vm.wheel_x, system.speed) if system.track.has_matrices
             else None)
    k_H = np.asarray(system.contact.stiffness(vm.static_loads), dtype=float)
    delays = (vm.wheel_x[0] - vm.wheel_x) / system.speed
    return LinearSystem(vehicle=vm, track=track, k_H=k_H, static_loads=vm.static_loads,
                        delays=delays, speed=system.speed, prescribed=prescribed)
