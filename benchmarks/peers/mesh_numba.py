"""numba peer of the fixed-mesh problems (``bench_mesh``): ``@njit(parallel=True)``,
``prange`` over realisations.

Written the way a competent numba user would: one compiled function; the outer loop over
realisations a ``prange``; each realisation's state (vehicle + track, ``n = n_v + n_t``) and
its RK4 stage vectors in local arrays allocated once per realisation; the time loop inside.
One stage's acceleration, in plain loops:

* vehicle: ``a_v = g_v - A_K q - A_C q' - W P`` (dense, ``n_v`` is small);
* track: ``f = f_g - K u - C u'`` by loops over the ``2p + 1`` band offsets (the band
  storage of :func:`taichi_rail.band_storage.to_band`; ``C`` is skipped when it is zero),
  the support elements (pad between rail and sleeper, ballast under the sleeper, the
  per-realisation ballast factors, no tension with lift-off except in a hung sleeper's pad),
  the wheel loads through the cubic shape-function polynomials of the element under each
  wheel, then ``M a = f`` by the banded Cholesky factor (:meth:`FixedMesh.cholesky_band`):
  a forward and a back substitution over the band;
* contact: Catmull-Rom irregularity, rail displacement under the wheel from the same shape
  functions, nonlinear Hertz ``P = c_H max(δ, 0)^1.5``.

Same equations and update order as :func:`taichi_rail.reference.advance` (RK4); no wheel
flats, no moving window, no records. ``fastmath`` off (IEEE, like Taichi and numpy),
``cache=True`` (compiled code kept on disk next to this file or under ``NUMBA_CACHE_DIR``).
Threads: ``NUMBA_NUM_THREADS`` / :func:`numba.set_num_threads`.
"""

from __future__ import annotations

import importlib.util
import time

import numpy as np

from taichi_rail.band_storage import to_band

NAME = "numba"

try:  # the kernels need numba; the rest of the module (unavailable()) does not
    from numba import njit, prange
except ImportError:  # pragma: no cover - numba is in the bench extra only
    njit = None


def unavailable() -> str | None:
    """``None`` if numba can be imported, else a message."""
    return None if importlib.util.find_spec("numba") else "numba is not installed"


if njit is not None:

    @njit(inline="always", fastmath=False, cache=True)
    def _locate(x, x_rel, inv_l, ne):
        """Element (-1 off the mesh) and local coordinate of mesh distance ``x``."""
        s = (x + x_rel) * inv_l
        e = int(np.floor(s))
        xi = s - e
        if e < 0 or e >= ne:
            e = -1
        return e, xi

    @njit(inline="always", fastmath=False, cache=True)
    def _shape(sc, k, xi):
        return sc[k, 0] + xi * (sc[k, 1] + xi * (sc[k, 2] + xi * sc[k, 3]))

    @njit(fastmath=False, cache=True)
    def _accel(y, v, P, xs, nv, AK, AC, gv, W, Kb, Cb, damped, Lc, grav, edofs, sc,
               x_rel, inv_l, sdofs, kp, cp, kb, cb, lift, scale, out):
        """Accelerations ``out`` (n,) of one realisation for forces ``P`` (n_w,) with the
        wheels at mesh distances ``xs`` (n_w,)."""
        nt = Kb.shape[0]
        p = (Kb.shape[1] - 1) // 2
        nw = P.shape[0]
        ne = edofs.shape[0]
        # vehicle
        for i in range(nv):
            acc = gv[i]
            for k in range(nv):
                acc -= AK[i, k] * y[k] + AC[i, k] * v[k]
            for j in range(nw):
                acc -= W[i, j] * P[j]
            out[i] = acc
        # track: own weight minus the banded K u (and C u')
        for i in range(nt):
            acc = grav[i]
            lo = max(0, p - i)
            hi = min(2 * p + 1, nt - i + p)
            for q in range(lo, hi):
                acc -= Kb[i, q] * y[nv + i - p + q]
            if damped:
                for q in range(lo, hi):
                    acc -= Cb[i, q] * v[nv + i - p + q]
            out[nv + i] = acc
        # support elements: pad (rail - sleeper), ballast (sleeper - ground)
        for s in range(sdofs.shape[0]):
            rd = nv + sdofs[s, 0]
            zd = nv + sdofs[s, 1]
            dp = y[rd] - y[zd]
            fp = kp * dp + cp * (v[rd] - v[zd])
            db = y[zd]
            fb = scale[s] * (kb * db + cb * v[zd])
            if lift:
                if scale[s] > 0.0:  # a hung sleeper hangs from its pad (tension allowed)
                    if dp > 0.0:
                        fp = max(fp, 0.0)
                    else:
                        fp = 0.0
                if db > 0.0:
                    fb = max(fb, 0.0)
                else:
                    fb = 0.0
            out[rd] -= fp
            out[zd] += fp - fb
        # wheel loads through the shape functions of the element under each wheel
        for j in range(nw):
            e, xi = _locate(xs[j], x_rel, inv_l, ne)
            if e >= 0:
                for k in range(4):
                    d = edofs[e, k]
                    if d >= 0:
                        out[nv + d] += _shape(sc, k, xi) * P[j]
        # M a = f: L z = f (forward), then L^T a = z (back), banded
        for i in range(nt):
            acc = out[nv + i]
            for q in range(max(0, p - i), p):
                acc -= Lc[i, q] * out[nv + i - p + q]
            out[nv + i] = acc * Lc[i, p]
        for i in range(nt - 1, -1, -1):
            acc = out[nv + i]
            for q in range(1, min(p, nt - 1 - i) + 1):
                acc -= Lc[i, p + q] * out[nv + i + q]
            out[nv + i] = acc * Lc[i, p]

    @njit(fastmath=False, cache=True)
    def _contact(y, t, prof, r, x0, c, inv_dx, wd, wx, nv, edofs, sc, x_lead_rel, inv_l,
                 cH, out):
        """Hertz forces ``out`` (n_w,) of realisation ``r`` at time ``t``."""
        npts = prof.shape[1]
        ne = edofs.shape[0]
        for j in range(out.shape[0]):
            s = (x0 + c * t + wx[j]) * inv_dx
            i = min(max(int(np.floor(s)), 1), npts - 3)
            f = s - i
            p0, p1, p2, p3 = prof[r, i - 1], prof[r, i], prof[r, i + 1], prof[r, i + 2]
            xi_irr = p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                      + f * (3.0 * (p1 - p2) + p3 - p0)))
            w = 0.0
            e, xi = _locate(c * t + wx[j], x_lead_rel, inv_l, ne)
            if e >= 0:
                for k in range(4):
                    d = edofs[e, k]
                    if d >= 0:
                        w += _shape(sc, k, xi) * y[nv + d]
            dd = max(y[wd[j]] - xi_irr - w, 0.0)
            out[j] = cH * dd * np.sqrt(dd)

    @njit(parallel=True, fastmath=False, cache=True)
    def _advance(y, v, P, prof, scale, AK, AC, gv, W, wd, wx, Kb, Cb, damped, Lc, grav,
                 edofs, sc, sdofs, kp, cp, kb, cb, lift, x_rel, inv_l, s0, nsteps, dt, x0, c,
                 inv_dx, cH):
        """``nsteps`` RK4 steps of every realisation (rows of ``y, v, P``), in place, from
        global step ``s0``."""
        R, n = y.shape
        nw = P.shape[1]
        nv = AK.shape[0]
        for r in prange(R):
            yy = y[r].copy()
            vv = v[r].copy()
            PP = P[r].copy()
            sr = scale[r]
            y2 = np.empty(n)
            v2 = np.empty(n)
            y3 = np.empty(n)
            v3 = np.empty(n)
            y4 = np.empty(n)
            v4 = np.empty(n)
            a1 = np.empty(n)
            a2 = np.empty(n)
            a3 = np.empty(n)
            a4 = np.empty(n)
            Q = np.empty(nw)
            xs = np.empty(nw)
            h = 0.5 * dt
            for k in range(nsteps):
                t = (s0 + k) * dt
                tn = (s0 + k + 1) * dt
                for j in range(nw):
                    xs[j] = c * t + wx[j]
                _accel(yy, vv, PP, xs, nv, AK, AC, gv, W, Kb, Cb, damped, Lc, grav, edofs,
                       sc, x_rel, inv_l, sdofs, kp, cp, kb, cb, lift, sr, a1)
                for i in range(n):
                    y2[i] = yy[i] + h * vv[i]
                    v2[i] = vv[i] + h * a1[i]
                _contact(y2, t + h, prof, r, x0, c, inv_dx, wd, wx, nv, edofs, sc, x_rel,
                         inv_l, cH, Q)
                for j in range(nw):
                    xs[j] = c * (t + h) + wx[j]
                _accel(y2, v2, Q, xs, nv, AK, AC, gv, W, Kb, Cb, damped, Lc, grav, edofs,
                       sc, x_rel, inv_l, sdofs, kp, cp, kb, cb, lift, sr, a2)
                for i in range(n):
                    y3[i] = yy[i] + h * v2[i]
                    v3[i] = vv[i] + h * a2[i]
                _contact(y3, t + h, prof, r, x0, c, inv_dx, wd, wx, nv, edofs, sc, x_rel,
                         inv_l, cH, Q)
                _accel(y3, v3, Q, xs, nv, AK, AC, gv, W, Kb, Cb, damped, Lc, grav, edofs,
                       sc, x_rel, inv_l, sdofs, kp, cp, kb, cb, lift, sr, a3)
                for i in range(n):
                    y4[i] = yy[i] + dt * v3[i]
                    v4[i] = vv[i] + dt * a3[i]
                _contact(y4, tn, prof, r, x0, c, inv_dx, wd, wx, nv, edofs, sc, x_rel,
                         inv_l, cH, Q)
                for j in range(nw):
                    xs[j] = c * tn + wx[j]
                _accel(y4, v4, Q, xs, nv, AK, AC, gv, W, Kb, Cb, damped, Lc, grav, edofs,
                       sc, x_rel, inv_l, sdofs, kp, cp, kb, cb, lift, sr, a4)
                for i in range(n):
                    yy[i] = yy[i] + (dt / 6.0) * (vv[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
                    vv[i] = vv[i] + (dt / 6.0) * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
                _contact(yy, tn, prof, r, x0, c, inv_dx, wd, wx, nv, edofs, sc, x_rel, inv_l,
                         cH, PP)
            for i in range(n):
                y[r, i] = yy[i]
                v[r, i] = vv[i]
            for j in range(nw):
                P[r, j] = PP[j]


def arrays(model) -> dict:
    """The model's arrays as the peer passes them (band storage, Cholesky factor, …)."""
    m = model.mesh
    if model.prescribed or model.linear:
        raise NotImplementedError("the mesh peers integrate the nonlinear Hertz law only")
    if m.window_bay > 0:
        raise NotImplementedError("the mesh peers have no moving window")
    if m.shape_coeffs.shape != (4, 4):
        raise NotImplementedError("the mesh peers take cubic shape functions (4, 4)")
    p = m.band
    ns = m.n_s
    kp, cp, kb, cb = (float(x) for x in m.support_constants)
    f64 = np.ascontiguousarray
    return dict(
        AK=f64(model.A_K, dtype=float), AC=f64(model.A_C, dtype=float),
        gv=f64(model.g_v, dtype=float), W=f64(model.W, dtype=float),
        wd=f64(model.wheel_dofs, dtype=np.int64), wx=f64(model.wheel_x, dtype=float),
        Kb=f64(to_band(m.K, p)), Cb=f64(to_band(m.C, p)), damped=bool(np.any(m.C)),
        Lc=f64(m.cholesky_band()), grav=f64(m.gravity, dtype=float),
        edofs=f64(m.element_dofs, dtype=np.int64), sc=f64(m.shape_coeffs, dtype=float),
        sdofs=f64(m.support_dofs.reshape(ns, 2), dtype=np.int64),
        kp=kp, cp=cp, kb=kb, cb=cb, lift=bool(m.lift_off),
        x_rel=float(model.x_lead0 - m.x_start), inv_l=float(1.0 / m.element_length),
        c=float(model.speed), cH=float(model.c_H))


def advance(model, state, profiles, steps: int, dt: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Advance copies of ``state``'s rows by ``steps`` RK4 steps of ``dt`` [s] from
    global step ``state.step``; returns the final ``y``, ``v`` (R, n), contact forces
    (R, n_w) [N] and the seconds the compiled call took (the first call
    of a process includes numba's compilation, or its load from the cache)."""
    if profiles.flat_shape is not None and np.any(profiles.flat_shape[:, 0] > 0):
        raise NotImplementedError("the mesh peers have no wheel flats")
    a = arrays(model)
    profiles.check_covers(model, (state.step + steps) * dt)
    y = np.ascontiguousarray(state.y, dtype=float).copy()
    v = np.ascontiguousarray(state.v, dtype=float).copy()
    P = np.ascontiguousarray(state.force, dtype=float).copy()
    R = y.shape[0]
    ns = model.mesh.n_s
    scale = (np.ones((R, max(ns, 1))) if state.support is None
             else np.ascontiguousarray(state.support, dtype=float))
    t0 = time.perf_counter()
    _advance(y, v, P, np.ascontiguousarray(profiles.values), scale, a["AK"], a["AC"],
             a["gv"], a["W"], a["wd"], a["wx"], a["Kb"], a["Cb"], a["damped"], a["Lc"],
             a["grav"], a["edofs"], a["sc"], a["sdofs"], a["kp"], a["cp"], a["kb"], a["cb"],
             a["lift"], a["x_rel"], a["inv_l"], int(state.step), int(steps), float(dt),
             float(profiles.x0), a["c"], float(1.0 / profiles.dx), a["cH"])
    return y, v, P, time.perf_counter() - t0


def run(model, state, profiles, steps: int, dt: float) -> tuple[np.ndarray, float]:
    """:func:`advance`'s final contact forces (R, n_w) [N] and seconds."""
    _, _, P, seconds = advance(model, state, profiles, steps, dt)
    return P, seconds
