"""Numpy reference integrator, vectorised over realisations (small cases, tests).

Same interface and the same update formulas as :func:`taichi_rail.kernels.advance` (each
integrator's :meth:`~taichi_rail.integrators.Integrator.numpy_step`, the twin of the Taichi
stage code it gives the kernel); it pins the Taichi kernel to round-off in the tests and is
the numpy peer of the benchmarks.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from .co_moving_model import EnsembleState, ProfileGrid
from .implicit import operators
from .integrators import Integrator, get_integrator
from .records import Records
from .time_domain_model import TimeDomainModel


def contact_forces(model: TimeDomainModel, y: np.ndarray, profiles: ProfileGrid,
                   t: float, offset: float = 0.0) -> np.ndarray:
    """Contact forces (R, n_w) [N] for displacements ``y`` (R, n) at time ``t`` [s]
    (irregularity and wheel flats; the rail under the wheels where they are at ``t``; the
    model's contact law, in series with an interior flexibility where it has one)."""
    if model.prescribed:
        return np.broadcast_to(model.static_loads, (y.shape[0], model.n_w)).copy()
    return model.contact_law(compressions(model, y, profiles, t, offset), t, offset)


def compressions(model: TimeDomainModel, y: np.ndarray, profiles: ProfileGrid, t: float,
                 offset: float = 0.0) -> np.ndarray:
    """Hertz compressions (R, n_w) [m] of displacements ``y`` (R, n) at time ``t`` [s]."""
    X = profiles.x0 + model.speed * t + model.wheel_x[None, :]
    X = np.broadcast_to(X, (y.shape[0], model.n_w))
    xi = profiles.at(X) + profiles.flat_depth(model.speed * t)
    return model.compression(y, xi, t, offset)


def implicit_rhs(model: TimeDomainModel, integrator: Integrator, profiles: ProfileGrid,
                 dt: float, offset: float) -> dict:
    """What an implicit integrator's :meth:`~taichi_rail.integrators.Newmark.numpy_step`
    needs besides ``accel`` and ``contact``: the operators, the compressions, the contact
    law and its slope, ``d delta / d y`` (n_w, n) and the accelerations per newton of each
    contact force (n, n_w), both where the wheels are at ``t``, dense (small cases), and
    ``local(t)``, the interior flexibility under the wheels (n_w,) [m/N] in series with the
    Hertz springs (``None`` without one)."""
    n, nw = model.n, model.n_w
    zero_xi = np.zeros((n, nw))

    def gradient(t: float) -> np.ndarray:
        return (model.compression(np.eye(n), zero_xi, t, offset)
                - model.compression(np.zeros((n, n)), zero_xi, t, offset)).T

    def loads(t: float) -> np.ndarray:
        z = np.zeros((nw, n))
        return (model.acceleration(z, z, np.eye(nw), t, None, offset)
                - model.acceleration(z, z, np.zeros((nw, nw)), t, None, offset)).T

    local = None
    if model.interior_flexibility:
        def local(t: float) -> np.ndarray:
            return model.local_flexibility(t, offset)

    return dict(ops=operators(model, integrator, dt), local=local,
                compression=lambda y, t: compressions(model, y, profiles, t, offset),
                law=model.contact_force, slope=model.contact_slope, gradient=gradient,
                loads=loads, static=model.static_loads, prescribed=model.prescribed)


def advance(model: TimeDomainModel, integrator: str | Integrator, state: EnsembleState,
            records: Records, profiles: ProfileGrid, *, steps: int, dt: float) -> None:
    """Advance ``state`` by ``steps`` steps of ``dt`` [s] in place, updating ``records``.

    Parameters
    ----------
    model: the case. integrator: ``"rk4"``, ``"zhai"``, ``"newmark"`` or an :class:`Integrator`.
    state: (R, n) arrays, advanced in place; ``state.step`` counts global steps.
    records: reductions and histories, updated in place at the end of every step.
    profiles: one profile row per realisation (R rows).
    steps: number of steps. dt: time step [s].
    """
    integ = get_integrator(integrator)
    layout = model.supports
    if layout is not None and layout.offsets and state.support is not None:
        _advance_each(model, integ, state, records, profiles, steps=steps, dt=dt)
        return
    profiles.check_covers(model, (state.step + steps) * dt)
    y, v, ap = state.y, state.v, state.a_prev
    P = state.force
    # a copy: a moving window shifts it below (model.shift_window), and state.support gets
    # the result
    sc = None if state.support is None else state.support.copy()

    y, v, ap = y.copy(), v.copy(), ap.copy()
    for k in range(steps):
        s = state.step + k
        t_next = (s + 1) * dt
        off = model.window_offset(s, dt)
        if s > 0 and off != model.window_offset(s - 1, dt):
            model.shift_window(y, v, ap, sc)

        def accel(y, v, P, t, off=off):
            return model.acceleration(y, v, P, t, sc, off)

        def force(y, t, off=off):
            return contact_forces(model, y, profiles, t, off)

        rhs = SimpleNamespace(accel=accel, contact=force)
        if integ.implicit:
            rhs.__dict__.update(implicit_rhs(model, integ, profiles, dt, off))
        y, v, ap = integ.numpy_step(rhs, s, dt, y, v, ap, P)
        P = force(y, t_next)
        rail = model.rail_under_wheels(y, P, t_next, off)
        records.update(s + 1, P, model.static_loads, dt, rail,
                       model.track_record(y, v, t_next, sc, off))
    state.y[...], state.v[...], state.a_prev[...], state.force[...] = y, v, ap, P
    if sc is not None:
        state.support[...] = sc
    state.step += steps


def _advance_each(model, integ: Integrator, state: EnsembleState, records: Records,
                  profiles: ProfileGrid, *, steps: int, dt: float) -> None:
    """:func:`advance` with per-realisation start offsets (the last support column,
    :class:`~taichi_rail.fixed_mesh_model.SupportLayout`): each realisation alone, as the model
    with its leading wheel moved by its offset and no offset column (independent of the
    kernel's lane-by-lane positions)."""
    plain = replace(model.supports, offsets=False)
    for r in range(state.y.shape[0]):
        one = slice(r, r + 1)
        sub = replace(model, x_lead0=model.x_lead0 + float(state.support[r, -1]),
                      supports=plain)
        st = EnsembleState(state.y[one].copy(), state.v[one].copy(), state.a_prev[one].copy(),
                           state.force[one].copy(), state.step,
                           state.support[one, :-1].copy())
        keep = r < records.history.shape[0]
        rec = Records(records.stats[one].copy(),
                      records.history[one].copy() if keep else records.history[:0].copy(),
                      records.every, records.level, records.record_from,
                      records.track[one].copy(), records.record_to)
        prof = ProfileGrid(profiles.values[one], profiles.dx, profiles.x0,
                           None if profiles.flat_phase is None else profiles.flat_phase[one],
                           profiles.flat_shape)
        advance(sub, integ, st, rec, prof, steps=steps, dt=dt)
        state.y[one], state.v[one], state.a_prev[one] = st.y, st.v, st.a_prev
        state.force[one], state.support[one, :-1] = st.force, st.support
        records.stats[one], records.track[one] = rec.stats, rec.track
        if keep:
            records.history[one] = rec.history
    state.step += steps
