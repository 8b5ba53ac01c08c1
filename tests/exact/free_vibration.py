"""The linearised loco-2dof on the rigid track in free vibration, integrated and in closed
form (the matrix exponential of its first-order system): the oracle of the implicit
integrators' order (tests/taichi_rail/test_newmark.py, test_hht.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from taichi_rail import HertzContact, System, vehicle_preset
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.integrators import linearised_matrices
from taichi_rail.records import Records
from taichi_rail.system import assemble
from taichi_rail.tracks import RigidTrack


def free_vibration(integrator: Any, dt: float, T: float, advance: Any
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(numerical, exact) displacement deviations (n,) [m] at ``T`` [s] of the linearised
    loco-2dof on the rigid track (40 m/s) released from a displaced state at rest, stepped by
    ``integrator`` (a name or an :class:`~taichi_rail.integrators.Integrator`) at ``dt`` [s]
    with ``advance`` (``kernels.advance`` or ``reference.advance``)."""
    system = System(vehicle_preset("loco-2dof"), RigidTrack(), HertzContact(linear=True), 40.0)
    model = build_model(system)
    M, C, K = linearised_matrices(assemble(system))
    n = model.n
    rest = EnsembleState.at_rest(model, np.zeros((1, model.n_w)))
    e0 = np.array([2e-3, -1e-3])[:n]
    state = rest.copy()
    state.y[0] += e0
    state.force[...] = model.contact_force(model.compression(state.y,
                                                             np.zeros((1, model.n_w))))
    steps = round(T / dt)
    grid = ProfileGrid(np.zeros((1, int(40.0 * T / 0.5) + 16)), 0.5, 2.0)
    advance(model, integrator, state, Records.empty(1, model.n_w), grid, steps=steps, dt=dt)
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    exact = scipy.linalg.expm(A * steps * dt) @ np.concatenate([e0, np.zeros(n)])
    return state.y[0] - rest.y[0], exact[:n]
