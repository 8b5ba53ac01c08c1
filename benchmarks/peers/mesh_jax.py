"""JAX peer of the fixed-mesh problems (``bench_mesh``): ``jax.vmap`` over realisations,
``lax.fori_loop`` over steps, ``jax.jit``, CPU, fp64 (``jax_enable_x64``).

Written the way a competent JAX user would: one pure function advancing one realisation,
vectorised with ``vmap`` and compiled once per array shape with ``jit`` (the step count and
the first step are traced arguments, so one compilation serves every call of a shape). One
stage's acceleration, array-wise:

* vehicle: ``a_v = g_v - A_K q - A_C q' - W P``;
* track: ``f = f_g - K u - C u'`` with the banded ``K`` (and ``C``, when not zero) as a sum
  over the ``2p + 1`` band offsets of the band storage times shifted slices of the padded
  ``u``; the support elements' pad and ballast forces by gathers of the rail and sleeper
  DOFs (per-realisation ballast factors, lift-off by ``where``) and a scatter-add; the wheel
  loads through the cubic shape functions of the element under each wheel (gathered element
  DOFs, masked off the mesh and on constrained DOFs, scatter-add);
* ``M a = f`` by the **dense** ``M⁻¹`` matvec (under ``vmap`` one (R, n_t) x (n_t, n_t)
  matmul per stage: XLA has no banded triangular solve, and a ``cho_solve`` with the dense
  factor costs the same O(n_t²) as the matvec but in two serial triangular solves);
* contact: Catmull-Rom irregularity, rail displacement under the wheel from the same shape
  functions, nonlinear Hertz ``P = c_H max(δ, 0)^1.5``.

Same equations and update order as :func:`taichi_rail.reference.advance` (RK4); no wheel
flats, no moving window, no records. Compiled code is kept on disk when
``JAX_COMPILATION_CACHE_DIR`` is set (the persistent compilation cache).
"""

from __future__ import annotations

import importlib.util
import time
from typing import Any

import numpy as np

from taichi_rail.band_storage import to_band

from .jax_peer import _configure as configure_jax  # CPU, float64, persistent cache

NAME = "jax"

_RUN: dict = {}


def unavailable() -> str | None:
    """``None`` if jax can be imported, else a message."""
    return None if importlib.util.find_spec("jax") else "jax is not installed"


def _build(nv: int, p: int, damped: bool, lift: bool, has_supports: bool) -> Any:
    jax = configure_jax()
    import jax.numpy as jnp
    from jax import lax

    def one(y, v, P, prof, scale, c_arr, s0, nsteps):
        (AK, AC, gv, W, wd, wx, Kb, Cb, Minv, grav, edofs, sc, sdofs, kpcb, geo) = c_arr
        kp, cp, kb, cb = kpcb[0], kpcb[1], kpcb[2], kpcb[3]
        x_rel, inv_l, c, cH, x0, inv_dx, dt = (geo[0], geo[1], geo[2], geo[3], geo[4],
                                               geo[5], geo[6])
        nt = Kb.shape[0]
        ne = edofs.shape[0]
        npts = prof.shape[0]

        def weights(t):
            # element DOFs (n_w, 4) (0 where unused) and shape weights (n_w, 4) (0 off the
            # mesh and on constrained DOFs) of the wheels at time t
            s = (c * t + wx + x_rel) * inv_l
            e = jnp.floor(s).astype(jnp.int64)
            on = (e >= 0) & (e < ne)
            ec = jnp.clip(e, 0, ne - 1)
            xi = jnp.where(on, s - ec, 0.0)[:, None]
            N = sc[:, 0] + xi * (sc[:, 1] + xi * (sc[:, 2] + xi * sc[:, 3]))
            dofs = edofs[ec]
            use = on[:, None] & (dofs >= 0)
            return jnp.where(use, dofs, 0), jnp.where(use, N, 0.0)

        def band(B, x):
            xp = jnp.pad(x, (p, p))
            acc = B[:, 0] * xp[0:nt]
            for q in range(1, 2 * p + 1):
                acc = acc + B[:, q] * xp[q:q + nt]
            return acc

        def accel(y, v, P, t):
            av = gv - AK @ y[:nv] - AC @ v[:nv] - W @ P
            u, ud = y[nv:], v[nv:]
            f = grav - band(Kb, u)
            if damped:
                f = f - band(Cb, ud)
            if has_supports:
                r, z = sdofs[:, 0], sdofs[:, 1]
                dp, db = u[r] - u[z], u[z]
                fp = kp * dp + cp * (ud[r] - ud[z])
                fb = scale * (kb * db + cb * ud[z])
                if lift:
                    fp = jnp.where(scale <= 0.0, fp,
                                   jnp.where(dp > 0.0, jnp.maximum(fp, 0.0), 0.0))
                    fb = jnp.where(db > 0.0, jnp.maximum(fb, 0.0), 0.0)
                f = f.at[r].add(-fp).at[z].add(fp - fb)
            dofs, N = weights(t)
            f = f.at[dofs.reshape(-1)].add((N * P[:, None]).reshape(-1))
            return jnp.concatenate([av, Minv @ f])

        def contact(y, t):
            s = (x0 + c * t + wx) * inv_dx
            i = jnp.clip(jnp.floor(s).astype(jnp.int64), 1, npts - 3)
            f = s - i
            p0, p1, p2, p3 = prof[i - 1], prof[i], prof[i + 1], prof[i + 2]
            xi = p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                  + f * (3.0 * (p1 - p2) + p3 - p0)))
            dofs, N = weights(t)
            w = jnp.sum(N * y[nv + dofs], axis=1)
            d = jnp.maximum(y[wd] - xi - w, 0.0)
            return cH * d * jnp.sqrt(d)

        def step(k, carry):
            y, v, P = carry
            t = (s0 + k) * dt
            tn = (s0 + k + 1) * dt
            h = 0.5 * dt
            a1 = accel(y, v, P, t)
            y2, v2 = y + h * v, v + h * a1
            a2 = accel(y2, v2, contact(y2, t + h), t + h)
            y3, v3 = y + h * v2, v + h * a2
            a3 = accel(y3, v3, contact(y3, t + h), t + h)
            y4, v4 = y + dt * v3, v + dt * a3
            a4 = accel(y4, v4, contact(y4, tn), tn)
            y = y + (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            return y, v, contact(y, tn)

        return lax.fori_loop(0, nsteps, step, (y, v, P))

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None, None, None)))


def arrays(model, profiles, dt: float) -> tuple[tuple, tuple]:
    """The constant arrays the jitted function takes, and its static configuration."""
    m = model.mesh
    if model.prescribed or model.linear:
        raise NotImplementedError("the mesh peers integrate the nonlinear Hertz law only")
    if m.window_bay > 0:
        raise NotImplementedError("the mesh peers have no moving window")
    if m.shape_coeffs.shape != (4, 4):
        raise NotImplementedError("the mesh peers take cubic shape functions (4, 4)")
    p, ns = m.band, m.n_s
    sdofs = m.support_dofs.reshape(ns, 2) if ns else np.zeros((1, 2), dtype=np.int64)
    const = (np.asarray(model.A_K, float), np.asarray(model.A_C, float),
             np.asarray(model.g_v, float), np.asarray(model.W, float),
             np.asarray(model.wheel_dofs, np.int64), np.asarray(model.wheel_x, float),
             to_band(m.K, p), to_band(m.C, p), np.asarray(m.mass_inverse, float),
             np.asarray(m.gravity, float), np.asarray(m.element_dofs, np.int64),
             np.asarray(m.shape_coeffs, float), np.asarray(sdofs, np.int64),
             np.asarray(m.support_constants, float),
             np.array([model.x_lead0 - m.x_start, 1.0 / m.element_length, model.speed,
                       model.c_H, profiles.x0, 1.0 / profiles.dx, dt], dtype=float))
    static = (int(model.n_v), int(p), bool(np.any(m.C)), bool(m.lift_off), ns > 0)
    return const, static


def advance(model, state, profiles, steps: int, dt: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Advance copies of ``state``'s rows by ``steps`` RK4 steps of ``dt`` [s] from
    global step ``state.step``; returns the final ``y``, ``v`` (R, n), contact forces
    (R, n_w) [N] and the seconds the call took (the first call for an
    array shape includes the compilation)."""
    if profiles.flat_shape is not None and np.any(profiles.flat_shape[:, 0] > 0):
        raise NotImplementedError("the mesh peers have no wheel flats")
    import jax

    const, static = arrays(model, profiles, dt)
    profiles.check_covers(model, (state.step + steps) * dt)
    if static not in _RUN:
        _RUN[static] = _build(*static)
    fn = _RUN[static]
    R = state.y.shape[0]
    ns = model.mesh.n_s
    scale = (np.ones((R, max(ns, 1))) if state.support is None
             else np.asarray(state.support, dtype=float))
    t0 = time.perf_counter()
    out = fn(np.asarray(state.y, float), np.asarray(state.v, float),
             np.asarray(state.force, float), np.asarray(profiles.values, float), scale, const,
             np.int64(state.step), np.int64(steps))
    y, v, P = (np.asarray(x) for x in jax.block_until_ready(out))
    return y, v, P, time.perf_counter() - t0


def run(model, state, profiles, steps: int, dt: float) -> tuple[np.ndarray, float]:
    """:func:`advance`'s final contact forces (R, n_w) [N] and seconds."""
    _, _, P, seconds = advance(model, state, profiles, steps, dt)
    return P, seconds
