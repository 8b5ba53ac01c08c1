"""The Taichi ensemble kernel (ARCHITECTURE "The ensemble kernel").

One realisation per parallel lane (the outermost loop of :func:`advance`'s kernel), the time
loop inside it; state, profiles and reductions are arrays shaped by realisation (C order:
a realisation's state is contiguous, the CPU layout). The model matrices are passed as small
arrays; the shape of the problem (``n_v``, track DOFs and bandwidth, wheels, which DOFs the
wheels sit on, Hertz law, integrator) is fixed at compile time, so the small vehicle
matrix-vector products and the band offsets unroll; the loop over track DOFs does not.
A kernel is compiled once per :class:`KernelShape` (and cached on disk by Taichi).

Tracks plug in through a :class:`TrackHook`: the kernel body is written once and calls the
hook's Taichi functions for the rail displacement at a contact point and for the track
DOFs' accelerations under the contact forces. The vehicle DOFs of a lane are kept in
registers; the track DOFs in per-realisation arrays (the track columns of the state arrays,
plus five (R, n) stage buffers for RK4), so a track may have hundreds of DOFs.
:class:`BandedTrackHook` serves every co-moving track (rigid: no DOFs; discrete masses:
bandwidth 0; the FD beam in convected coordinates: bandwidth 2, non-symmetric).

Same update formulas, stage times and recording rules as :mod:`taichi_rail.reference`.
Random numbers are never drawn here (profiles arrive as arrays).
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from dataclasses import dataclass
from typing import Any

import numpy as np

from .initial_state import EnsembleModel, EnsembleState, ProfileGrid, to_band
from .integrators import Integrator, get_integrator
from .records import (
    ABOVE,
    COUNT,
    LOSS,
    MAX,
    MIN,
    N_STATS,
    RAIL_MAX,
    SUM,
    SUMSQ,
    UPCROSS,
    Records,
)


class TrackHook:
    """How a track model enters the ensemble kernel (the extension contract).

    The vehicle DOFs of a lane live in registers (small unrolled vectors); the track DOFs
    live in per-realisation arrays of shape (R, n) (the columns ``n_v ... n - 1`` of the
    state arrays and of the stage buffers), because a track can have hundreds of DOFs. A
    hook is built from a model and provides:

    * ``n_t``: the number of track DOFs, which follow the ``n_v`` vehicle DOFs in the state;
      ``n_ts``: the number of track statistics columns (at least 1);
    * ``key``: a hashable description of everything compile-time about the track (kernels
      are cached by it, so two hooks with the same key must generate the same code);
    * ``params(model, R) -> tuple`` of seven arrays passed to the kernel, in this order:
      four float64 2-D (``ta, tb, tc, td``), one float64 1-D (``tv``), one int32 2-D
      (``tix``) and one float64 (R, m) per-realisation array (``trl``); their meaning is the
      hook's business (each has at least one element);
    * ``functions(ti) -> (rail, accel, record, window, shift)``, five ``@ti.func``:
      ``rail(u, r, j, xj, ta, tb, tc, td, tv, tix, trl)`` the rail displacement [m] under
      wheel ``j`` (a compile-time int) of realisation ``r`` from the (R, n) array ``u``, with
      ``xj`` [m] the distance of the wheel from the leading wheel's start position;
      ``accel(u, ud, r, P, xs, ta, ..., trl, out)`` writes the track DOFs' accelerations
      [m/s²] into ``out[r, n_v + i]`` for displacements ``u``, velocities ``ud`` and contact
      forces ``P`` (length ``n_w``, [N], downward on the rail) with the wheels at ``xs``
      (length ``n_w``, as ``xj``); ``out`` must not be ``u`` or ``ud``;
      ``record(u, ud, r, xs, ta, ..., trl, ts)`` folds this step's track probes into the
      running maxima ``ts[r, :]`` (R, n_ts); ``window(s, dt, c, td)`` the number of bays a
      moving window has advanced at the start of step ``s`` (0 without one) and
      ``shift(y, v, ap, r, tc)`` advances the track state of realisation ``r`` by one bay
      (the kernel subtracts ``window * window_bay`` from every wheel position given to the
      hook; ``window_bay`` is the hook's attribute, 0 without a window).

    The kernel body (integrator stages, contact law, records) is written once and calls only
    these. :class:`BandedTrackHook` serves the co-moving tracks, :class:`MeshTrackHook` the
    tracks on a fixed mesh.
    """

    n_t: int
    n_ts: int = 1
    window_bay: float = 0.0
    key: tuple

    def params(self, model: Any, R: int) -> tuple[np.ndarray, ...]:  # pragma: no cover
        raise NotImplementedError

    def functions(self, ti: Any) -> tuple[Any, Any, Any]:  # pragma: no cover - interface
        raise NotImplementedError


def _i32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int32)


class BandedTrackHook(TrackHook):
    """Every co-moving track: lumped mass, banded ``M^-1 K`` and ``M^-1 C`` (bandwidth b,
    non-symmetric allowed), a gravity vector and at most two track DOFs per wheel.

    ``rigid`` is ``n_t = 0`` (no track code is generated), ``discrete-masses`` is b = 0 with
    one DOF of weight 1 per wheel, ``beam-fd`` is b = 2 (pentadiagonal stiffness, tridiagonal
    gyroscopic damping) with a wheel between two nodes on two weights. The band loop runs
    over ``2 b + 1`` unrolled offsets; at the two ends the neighbour index is clamped and its
    coefficient is zero in the banded storage (:func:`~taichi_rail.initial_state.to_band`).
    The contact DOF indices are compile-time, their weights are data. Arrays: ``ta`` = the
    banded ``M^-1 K``, ``tb`` = ``M^-1 C``, ``tc`` = contact weights, ``td`` = contact
    loads, ``tv`` = gravity; no track statistics (the rail displacement is per wheel).
    """

    def __init__(self, model: EnsembleModel) -> None:
        self.n_v, self.n_t, self.band = model.n_v, model.n_t, model.band
        self.n_ts = 1
        self.contact = tuple(tuple(int(i) for i in row) for row in model.contact_index)
        self.key = ("banded", self.n_v, self.n_t, self.band, self.contact)

    def params(self, model: EnsembleModel, R: int) -> tuple[np.ndarray, ...]:
        dummy_i, dummy_r = np.zeros((1, 1), dtype=np.int32), np.zeros((1, 1))
        if model.n_t == 0:
            z = np.zeros((1, 1))
            return (z, z, np.zeros((model.n_w, 2)), np.zeros((model.n_w, 2)), np.zeros(1),
                    dummy_i, dummy_r)
        return (_f64(model.track_K), _f64(model.track_C), _f64(model.contact_weight),
                _f64(model.contact_load), _f64(model.track_g), dummy_i, dummy_r)

    def functions(self, ti: Any) -> tuple[Any, Any, Any]:
        nv, nt, b, contact = self.n_v, self.n_t, self.band, self.contact
        nw = len(contact)

        @ti.func
        def rail(u: ti.template(), r, j: ti.template(), xj, ta: ti.template(),
                 tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                 tix: ti.template(), trl: ti.template()):
            w = 0.0
            if ti.static(contact[j][0] >= 0):
                w = tc[j, 0] * u[r, contact[j][0]] + tc[j, 1] * u[r, contact[j][1]]
            return w

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, ta: ti.template(),
                  tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                  tix: ti.template(), trl: ti.template(), out: ti.template()):
            if ti.static(nt > 0):
                for i in range(nt):
                    acc = tv[i]
                    for q in ti.static(range(2 * b + 1)):
                        k = ti.max(0, ti.min(nt - 1, i - b + q)) + nv
                        acc -= ta[i, q] * u[r, k] + tb[i, q] * ud[r, k]
                    out[r, nv + i] = acc
                for j in ti.static(range(nw)):
                    for s in ti.static(range(2)):
                        out[r, contact[j][s]] += td[j, s] * P[j]

        @ti.func
        def record(u: ti.template(), ud: ti.template(), r, xs, ta: ti.template(),
                   tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                   tix: ti.template(), trl: ti.template(), ts: ti.template()):
            pass

        @ti.func
        def window(s, dt, c, td: ti.template()):
            return 0

        @ti.func
        def shift(y: ti.template(), v: ti.template(), ap: ti.template(), r,
                  tc: ti.template()):
            pass

        return rail, accel, record, window, shift


class MeshTrackHook(TrackHook):
    """A track on a fixed mesh (:class:`~taichi_rail.fixed_mesh.FixedMesh`): consistent banded
    mass solved per stage by its banded Cholesky factor, banded linear ``K`` and ``C``, the
    support elements (pads, sleepers' ballast; per-realisation ballast factors; no tension
    with lift-off) in a loop over sleepers, and the contact points moving over the mesh
    through the element shape functions.

    Arrays: ``ta`` = banded ``K`` (n_t, 2p + 1), ``tb`` = banded ``C``, ``tc`` = the Cholesky
    storage of :meth:`FixedMesh.cholesky_band`, ``td`` = rows 0–3 shape coefficients, rows 4–5
    the moment coefficients (a, b) per DOF, row 6 ``(x_lead0 - x_start, 1 / l, k_pad, c_pad)``,
    row 7 ``(k_ballast, c_ballast, first recorded sleeper, stop)``, then one row of weights
    per probe; ``tv`` = own-weight load; ``tix`` = element DOFs (n_e rows), then the support
    DOF pairs (n_s rows), then the probe DOFs (one row per probe, -1 unused); rows of ``td``
    and ``tix`` are ``max(4, largest probe)`` wide; ``trl`` = ballast
    factors (R, n_s). Compile time: n_t, p, n_e, n_s, lift-off, the probes' sizes.
    """

    def __init__(self, model: Any) -> None:
        m = model.mesh
        self.n_v, self.n_t, self.band = model.n_v, m.n_t, m.band
        self.n_e, self.n_s = m.n_e, m.n_s
        self.n_probe = len(m.probes)
        self.width = max([4] + [len(d) for _, d, _ in m.probes])
        self.n_ts = 3 + self.n_probe
        self.lift_off = bool(m.lift_off)
        self.window_bay = float(m.window_bay)
        self.window_dofs = int(m.window_dofs)
        self.damped = bool(np.any(m.C))  # fe-discrete: the rail alone has no damping
        self.key = ("mesh", self.n_v, self.n_t, self.band, self.n_e, self.n_s,
                    self.n_probe, self.width, self.lift_off, model.n_w, self.window_bay > 0,
                    self.window_dofs, self.damped)
        self.n_w = model.n_w

    def params(self, model: Any, R: int) -> tuple[np.ndarray, ...]:
        m = model.mesh
        p = self.band
        W = self.width
        td = np.zeros((8 + self.n_probe, W))
        td[0:4, :4] = m.shape_coeffs
        td[4, :4] = m.moment_coeffs[:, 0]
        td[5, :4] = m.moment_coeffs[:, 1]
        kp, cp, kb, cb = m.support_constants
        td[6, :4] = (model.x_lead0 - m.x_start, 1.0 / m.element_length, kp, cp)
        td[7, :4] = (kb, cb, m.record_sleepers[0], m.record_sleepers[1])
        tix = np.full((self.n_e + self.n_s + self.n_probe, W), -1, dtype=np.int32)
        tix[:self.n_e, :4] = m.element_dofs
        tix[self.n_e:self.n_e + self.n_s, :2] = m.support_dofs
        for k, (_, dofs, w) in enumerate(m.probes):
            tix[self.n_e + self.n_s + k, :len(dofs)] = dofs
            td[8 + k, :len(w)] = w
        tc = np.concatenate([m.cholesky_band(), m.rest_state[:, None]], axis=1)
        td = np.concatenate([td, np.zeros((1, W))])
        td[-1, 0] = m.window_bay if m.window_bay > 0 else 1.0  # bay of a moving window
        return (_f64(to_band(m.K, p)), _f64(to_band(m.C, p)), _f64(tc),
                _f64(td), _f64(m.gravity), _i32(tix),
                np.ones((R, max(self.n_s, 1))))

    def functions(self, ti: Any) -> tuple[Any, Any, Any]:
        nv, nt, p, ne, ns = self.n_v, self.n_t, self.band, self.n_e, self.n_s
        nprobe, lift, nw, width = self.n_probe, self.lift_off, self.n_w, self.width
        windowed, wd_dofs, wrow = self.window_bay > 0, self.window_dofs, 8 + self.n_probe
        damped = self.damped
        f64 = ti.f64

        @ti.func
        def locate(x, td: ti.template()):
            # element (clamped to the mesh), local coordinate and 1.0 / 0.0 for on / off the
            # mesh, branch-free: every wheel's code is unrolled in several places, and
            # selects instead of branches keep the kernel's compile time down
            s = (x + td[6, 0]) * td[6, 1]
            e = ti.cast(ti.floor(s), ti.i32)
            xi = s - ti.cast(e, f64)
            on = ti.select((e >= 0) & (e < ne), 1.0, 0.0)
            return ti.max(0, ti.min(ne - 1, e)), xi, on

        @ti.func
        def weight(k: ti.template(), e, xi, on, td: ti.template(), tix: ti.template()):
            # the element's DOF k (0 where constrained) and its shape-function weight (0
            # there and off the mesh)
            d = tix[e, k]
            return ti.max(d, 0), shape(k, xi, td) * ti.select(d >= 0, on, 0.0)

        @ti.func
        def shape(k: ti.template(), xi, td: ti.template()):
            return td[k, 0] + xi * (td[k, 1] + xi * (td[k, 2] + xi * td[k, 3]))

        @ti.func
        def rail(u: ti.template(), r, j: ti.template(), xj, ta: ti.template(),
                 tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                 tix: ti.template(), trl: ti.template()):
            w = 0.0
            e, xi, on = locate(xj, td)
            for k in ti.static(range(4)):
                d, wk = weight(k, e, xi, on, td, tix)
                w += wk * u[r, nv + d]
            return w

        @ti.func
        def support(u: ti.template(), ud: ti.template(), r, s, td: ti.template(),
                    tix: ti.template(), trl: ti.template()):
            rd = nv + tix[ne + s, 0]
            zd = nv + tix[ne + s, 1]
            dp = u[r, rd] - u[r, zd]
            fp = td[6, 2] * dp + td[6, 3] * (ud[r, rd] - ud[r, zd])
            db = u[r, zd]
            fb = trl[r, s] * (td[7, 0] * db + td[7, 1] * ud[r, zd])
            if ti.static(lift):
                if trl[r, s] > 0.0:  # a hung sleeper hangs from its pad (tension allowed)
                    fp = ti.max(fp, 0.0)
                    if dp <= 0.0:
                        fp = 0.0
                fb = ti.max(fb, 0.0)
                if db <= 0.0:
                    fb = 0.0
            return rd, zd, fp, fb

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, ta: ti.template(),
                  tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                  tix: ti.template(), trl: ti.template(), out: ti.template()):
            for i in range(nt):
                acc = tv[i]
                for q in ti.static(range(2 * p + 1)):
                    k = ti.max(0, ti.min(nt - 1, i - p + q)) + nv
                    acc -= ta[i, q] * u[r, k]
                    if ti.static(damped):
                        acc -= tb[i, q] * ud[r, k]
                out[r, nv + i] = acc
            if ti.static(ns > 0):
                for s in range(ns):
                    rd, zd, fp, fb = support(u, ud, r, s, td, tix, trl)
                    out[r, rd] -= fp
                    out[r, zd] += fp - fb
            for j in ti.static(range(nw)):
                e, xi, on = locate(xs[j], td)
                for k in ti.static(range(4)):
                    d, wk = weight(k, e, xi, on, td, tix)
                    out[r, nv + d] += wk * P[j]
            # M a = f by the banded Cholesky factor: forward (L z = f), then back (L^T a = z)
            for i in range(nt):
                acc = out[r, nv + i]
                for q in ti.static(range(p)):
                    acc -= tc[i, q] * out[r, nv + ti.max(0, i - p + q)]
                out[r, nv + i] = acc * tc[i, p]
            for ii in range(nt):
                i = nt - 1 - ii
                acc = out[r, nv + i]
                for q in ti.static(range(1, p + 1)):
                    acc -= tc[i, p + q] * out[r, nv + ti.min(nt - 1, i + q)]
                out[r, nv + i] = acc * tc[i, p]

        @ti.func
        def record(u: ti.template(), ud: ti.template(), r, xs, ta: ti.template(),
                   tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                   tix: ti.template(), trl: ti.template(), ts: ti.template()):
            if ti.static(ns > 0):
                lo = ti.cast(td[7, 2], ti.i32)
                hi = ti.cast(td[7, 3], ti.i32)
                for s in range(lo, hi):
                    rd, zd, fp, fb = support(u, ud, r, s, td, tix, trl)
                    ts[r, 0] = ti.max(ts[r, 0], fp)
                    ts[r, 1] = ti.max(ts[r, 1], fb)
            for j in ti.static(range(nw)):
                e, xi, on = locate(xs[j], td)
                mom = 0.0
                for k in ti.static(range(4)):
                    d = tix[e, k]
                    mk = (td[4, k] + xi * td[5, k]) * ti.select(d >= 0, on, 0.0)
                    mom += mk * u[r, nv + ti.max(d, 0)]
                ts[r, 2] = ti.max(ts[r, 2], mom)
            for q in ti.static(range(nprobe)):
                val = 0.0
                for k in ti.static(range(width)):
                    d = tix[ne + ns + q, k]
                    if d >= 0:
                        val += td[8 + q, k] * u[r, nv + d]
                ts[r, 3 + q] = ti.max(ts[r, 3 + q], val)

        @ti.func
        def window(s, dt, c, td: ti.template()):
            k = 0
            if ti.static(windowed):
                k = ti.cast(ti.floor(ti.cast(s, f64) * (c * dt / td[wrow, 0]) + 1e-9), ti.i32)
            return k

        @ti.func
        def shift(y: ti.template(), v: ti.template(), ap: ti.template(), r,
                  tc: ti.template()):
            if ti.static(windowed):
                for i in range(nt - wd_dofs):
                    y[r, nv + i] = y[r, nv + i + wd_dofs]
                    v[r, nv + i] = v[r, nv + i + wd_dofs]
                    ap[r, nv + i] = ap[r, nv + i + wd_dofs]
                for i in range(nt - wd_dofs, nt):
                    y[r, nv + i] = tc[i, 2 * p + 1]
                    v[r, nv + i] = 0.0
                    ap[r, nv + i] = 0.0

        return rail, accel, record, window, shift


@dataclass(frozen=True)
class KernelShape:
    """The compile-time description of a kernel.

    Attributes
    ----------
    n_v, n_w: vehicle DOFs and wheels. wheel_dofs: state index of each wheel.
    track: the hook's key. linear: linearised Hertz. integrator: ``"rk4"`` | ``"zhai"``.
    psi, phi: Zhai's parameters (unused by RK4).
    flats: whether each wheel has a wheel flat (its radius reduction is evaluated in the
    contact law). prescribed: moving forces (the contact forces are the static loads).
    pattern_kc, pattern_w: per vehicle DOF, the columns where ``A_K`` or ``A_C`` is nonzero
    and the wheels where ``W`` is (empty: dense).
    """

    n_v: int
    n_w: int
    wheel_dofs: tuple[int, ...]
    track: tuple
    linear: bool
    integrator: str
    psi: float = 0.5
    phi: float = 0.5
    flats: tuple[bool, ...] = ()
    prescribed: bool = False
    pattern_kc: tuple[tuple[int, ...], ...] = ()
    pattern_w: tuple[tuple[int, ...], ...] = ()


_KERNELS: dict[KernelShape, Any] = {}


def _build(shape: KernelShape, hook: TrackHook):
    """Compile (lazily, on first call) the kernel for ``shape``."""
    import taichi as ti

    from . import backend

    backend.ensure()
    nw, nt = shape.n_w, hook.n_t
    nv = max(shape.n_v, 1)  # moving forces have no vehicle DOFs: one idle register
    n = shape.n_v + nt
    nv_state = shape.n_v
    wd = shape.wheel_dofs
    linear, rk4 = shape.linear, shape.integrator == "rk4"
    prescribed = shape.prescribed
    flats = shape.flats or (False,) * nw
    pattern_kc, pattern_w = shape.pattern_kc, shape.pattern_w
    if not pattern_kc:  # no pattern given: dense
        pattern_kc = tuple(tuple(range(nv)) for _ in range(nv))
        pattern_w = tuple(tuple(range(nw)) for _ in range(nv))
    psi, phi = shape.psi, shape.phi
    rail, track_accel, track_record, window, shift = hook.functions(ti)
    wbay = hook.window_bay
    f64 = ti.f64
    nd1 = ti.types.ndarray(dtype=f64, ndim=1)
    nd2 = ti.types.ndarray(dtype=f64, ndim=2)
    nd3 = ti.types.ndarray(dtype=f64, ndim=3)
    ni2 = ti.types.ndarray(dtype=ti.i32, ndim=2)

    @ti.func
    def profile_at(prof: ti.template(), r, s):
        # Catmull-Rom, identical to initial_state.catmull_rom
        npts = prof.shape[1]
        i = ti.max(1, ti.min(ti.cast(ti.floor(s), ti.i32), npts - 3))
        f = s - ti.cast(i, f64)
        p0, p1, p2, p3 = prof[r, i - 1], prof[r, i], prof[r, i + 1], prof[r, i + 2]
        return p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                + f * (3.0 * (p1 - p2) + p3 - p0)))

    @ti.func
    def flat_depth(r, j: ti.template(), t, c, fp: ti.template(), fc: ti.template()):
        # wheel flat radius reduction (defects.wheel_flat_depth): fc[j] = (L, d, 2 pi r)
        x = c * t - fp[r, j]
        sm = x - fc[j, 2] * ti.floor(x / fc[j, 2])
        f = 0.0
        if x >= 0.0 and sm < fc[j, 0]:
            f = 0.5 * fc[j, 1] * (1.0 - ti.cos(2.0 * 3.141592653589793 * sm / fc[j, 0]))
        return f

    @ti.func
    def contact(yv, u: ti.template(), t, prof: ti.template(), r, wx: ti.template(),
                ps: ti.template(), kh: ti.template(), ds: ti.template(), ta: ti.template(),
                tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                tix: ti.template(), trl: ti.template(), fp: ti.template(),
                fc: ti.template(), x0, c, inv_dx, cH, xoff):
        # vehicle DOFs from the register vector yv, track DOFs from the (R, n) array u
        P = ti.Vector.zero(f64, nw)
        for j in ti.static(range(nw)):
            if ti.static(prescribed):
                P[j] = ps[j]
            else:
                X = x0 + c * t + wx[j]
                d = (yv[wd[j]] - profile_at(prof, r, X * inv_dx)
                     - rail(u, r, j, c * t + wx[j] - xoff, ta, tb, tc, td, tv, tix, trl))
                if ti.static(flats[j]):
                    d -= flat_depth(r, j, t, c, fp, fc)
                if ti.static(linear):
                    P[j] = ps[j] + kh[j] * (d - ds[j])
                else:
                    dd = ti.max(d, 0.0)
                    P[j] = cH * dd * ti.sqrt(dd)
        return P

    @ti.func
    def positions(t, c, wx: ti.template(), xoff):
        xs = ti.Vector.zero(f64, nw)
        for j in ti.static(range(nw)):
            xs[j] = c * t + wx[j] - xoff
        return xs

    @ti.func
    def vehicle_accel(y, v, P, AK: ti.template(), AC: ti.template(), gv: ti.template(),
                      W: ti.template()):
        # only the nonzero entries are generated (their pattern is compile-time): a train's
        # vehicles are uncoupled and a diagonal mass puts each contact force on its wheel
        # alone, so a dense unrolling would grow as n_v² and compile for minutes; skipping
        # a zero term changes no bit of the result
        a = ti.Vector.zero(f64, nv)
        if ti.static(nv_state > 0):
            for i in ti.static(range(nv)):
                acc = gv[i]
                for k in ti.static(pattern_kc[i]):
                    acc -= AK[i, k] * y[k] + AC[i, k] * v[k]
                for j in ti.static(pattern_w[i]):
                    acc -= W[i, j] * P[j]
                a[i] = acc
        return a

    @ti.func
    def track_stage(y: ti.template(), v: ti.template(), ys: ti.template(), vs: ti.template(),
                    acc: ti.template(), sy: ti.template(), sv: ti.template(), r,
                    weight: ti.template(), first: ti.template(), h):
        # RK4 bookkeeping on the track columns: add this stage's (velocity, acceleration)
        # with ``weight`` to the sums (start them on the first stage), then the next stage's
        # state (y + h vs, v + h acc) into (ys, vs)
        if ti.static(nt > 0):
            for i in range(nv_state, n):
                vi = vs[r, i]
                if ti.static(first):
                    vi = v[r, i]
                    sy[r, i] = vi
                    sv[r, i] = acc[r, i]
                else:
                    sy[r, i] += weight * vi
                    sv[r, i] += weight * acc[r, i]
                vs[r, i] = v[r, i] + h * acc[r, i]
                ys[r, i] = y[r, i] + h * vi

    @ti.kernel
    def kernel(y: nd2, v: nd2, ap: nd2, force: nd2, prof: nd2, stats: nd3, hist: nd3,
               ys: nd2, vs: nd2, acc: nd2, sy: nd2, sv: nd2,
               AK: nd2, AC: nd2, gv: nd1, W: nd2, ta: nd2, tb: nd2, tc: nd2, td: nd2,
               tv: nd1, tix: ni2, trl: nd2, ts: nd2, fp: nd2, fc: nd2,
               wx: nd1, ps: nd1, kh: nd1, ds: nd1,
               s0: ti.i32, nsteps: ti.i32, dt: f64, x0: f64, c: f64, inv_dx: f64, cH: f64,
               rec_from: ti.i32, rec_to: ti.i32, level: f64, every: ti.i32, n_keep: ti.i32):
        for r in range(y.shape[0]):
            yy = ti.Vector.zero(f64, nv)
            vv = ti.Vector.zero(f64, nv)
            aa = ti.Vector.zero(f64, nv)
            for i in ti.static(range(nv_state)):
                yy[i], vv[i], aa[i] = y[r, i], v[r, i], ap[r, i]
            st = ti.Matrix.zero(f64, nw, N_STATS)
            for j in ti.static(range(nw)):
                for q in ti.static(range(N_STATS)):
                    st[j, q] = stats[r, j, q]
            P = ti.Vector.zero(f64, nw)
            for j in ti.static(range(nw)):
                P[j] = force[r, j]
            for k in range(nsteps):
                s = s0 + k
                t = ti.cast(s, f64) * dt
                t_next = ti.cast(s + 1, f64) * dt
                kw = window(s, dt, c, td)
                if kw != window(s - 1, dt, c, td) and s > 0:
                    shift(y, v, ap, r, tc)
                xoff = ti.cast(kw, f64) * wbay
                a1 = vehicle_accel(yy, vv, P, AK, AC, gv, W)
                track_accel(y, v, r, P, positions(t, c, wx, xoff), ta, tb, tc, td, tv, tix, trl,
                            acc)
                if ti.static(rk4):
                    h = 0.5 * dt
                    track_stage(y, v, ys, vs, acc, sy, sv, r, 1.0, True, h)
                    y2 = yy + h * vv
                    v2 = vv + h * a1
                    P2 = contact(y2, ys, t + h, prof, r, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                                 trl, fp, fc, x0, c, inv_dx, cH, xoff)
                    a2 = vehicle_accel(y2, v2, P2, AK, AC, gv, W)
                    track_accel(ys, vs, r, P2, positions(t + h, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    track_stage(y, v, ys, vs, acc, sy, sv, r, 2.0, False, h)
                    y3 = yy + h * v2
                    v3 = vv + h * a2
                    P3 = contact(y3, ys, t + h, prof, r, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                                 trl, fp, fc, x0, c, inv_dx, cH, xoff)
                    a3 = vehicle_accel(y3, v3, P3, AK, AC, gv, W)
                    track_accel(ys, vs, r, P3, positions(t + h, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    track_stage(y, v, ys, vs, acc, sy, sv, r, 2.0, False, dt)
                    y4 = yy + dt * v3
                    v4 = vv + dt * a3
                    P4 = contact(y4, ys, t_next, prof, r, wx, ps, kh, ds, ta, tb, tc, td, tv,
                                 tix, trl, fp, fc, x0, c, inv_dx, cH, xoff)
                    a4 = vehicle_accel(y4, v4, P4, AK, AC, gv, W)
                    track_accel(ys, vs, r, P4, positions(t_next, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    yy = yy + (dt / 6.0) * (vv + 2.0 * v2 + 2.0 * v3 + v4)
                    vv = vv + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                    if ti.static(nt > 0):
                        for i in range(nv_state, n):
                            y[r, i] = y[r, i] + (dt / 6.0) * (sy[r, i] + vs[r, i])
                            v[r, i] = v[r, i] + (dt / 6.0) * (sv[r, i] + acc[r, i])
                else:
                    if s == 0:
                        aa = a1
                    yy = yy + dt * vv + ((0.5 + psi) * dt * dt) * a1 - (psi * dt * dt) * aa
                    vv = vv + ((1.0 + phi) * dt) * a1 - (phi * dt) * aa
                    aa = a1
                    if ti.static(nt > 0):
                        for i in range(nv_state, n):
                            ai = acc[r, i]
                            if s == 0:
                                ap[r, i] = ai
                            y[r, i] = (y[r, i] + dt * v[r, i] + ((0.5 + psi) * dt * dt) * ai
                                       - (psi * dt * dt) * ap[r, i])
                            v[r, i] = v[r, i] + ((1.0 + phi) * dt) * ai - (phi * dt) * ap[r, i]
                            ap[r, i] = ai
                P = contact(yy, y, t_next, prof, r, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                            trl, fp, fc, x0, c, inv_dx, cH, xoff)
                if s + 1 >= rec_from and s + 1 < rec_to:
                    for j in ti.static(range(nw)):
                        dP = P[j] - ps[j]
                        st[j, COUNT] += 1.0
                        st[j, SUM] += dP
                        st[j, SUMSQ] += dP * dP
                        st[j, MAX] = ti.max(st[j, MAX], P[j])
                        st[j, MIN] = ti.min(st[j, MIN], P[j])
                        # selects, not branches (this block is unrolled for every wheel)
                        st[j, LOSS] += ti.select(P[j] <= 0.0, dt, 0.0)
                        above = ti.select(dP > level, 1.0, 0.0)
                        st[j, UPCROSS] += ti.select((above == 1.0) & (st[j, ABOVE] == 0.0),
                                                    1.0, 0.0)
                        st[j, ABOVE] = above
                        st[j, RAIL_MAX] = ti.max(st[j, RAIL_MAX],
                                                 rail(y, r, j, c * t_next + wx[j] - xoff, ta,
                                                      tb, tc, td, tv, tix, trl))
                    track_record(y, v, r, positions(t_next, c, wx, xoff), ta, tb, tc, td, tv, tix,
                                 trl, ts)
                if r < n_keep and (s + 1) % every == 0:
                    kh_idx = (s + 1) // every - 1
                    if kh_idx < hist.shape[1]:
                        for j in ti.static(range(nw)):
                            hist[r, kh_idx, j] = P[j]
            for i in ti.static(range(nv_state)):
                y[r, i], v[r, i], ap[r, i] = yy[i], vv[i], aa[i]
            for j in ti.static(range(nw)):
                force[r, j] = P[j]
                for q in ti.static(range(N_STATS)):
                    stats[r, j, q] = st[j, q]

    return kernel


def kernel_for(model: EnsembleModel, integrator: str | Integrator,
               hook: TrackHook | None = None, flats: tuple[bool, ...] | None = None):
    """The (cached) compiled kernel and the hook for ``model`` (an
    :class:`~taichi_rail.initial_state.EnsembleModel` or a
    :class:`~taichi_rail.fixed_mesh.MeshEnsembleModel`) and ``integrator``; ``flats``: which
    wheels carry a wheel flat."""
    integ = get_integrator(integrator)
    if hook is None:
        hook = MeshTrackHook(model) if hasattr(model, "mesh") else BandedTrackHook(model)
    flats = tuple(bool(f) for f in flats) if flats is not None else (False,) * model.n_w
    shape = KernelShape(n_v=model.n_v, n_w=model.n_w,
                        wheel_dofs=tuple(int(i) for i in model.wheel_dofs), track=hook.key,
                        linear=model.linear, integrator=integ.name,
                        psi=getattr(integ, "psi", 0.5), phi=getattr(integ, "phi", 0.5),
                        flats=flats, prescribed=bool(getattr(model, "prescribed", False)),
                        pattern_kc=_pattern((np.asarray(model.A_K) != 0)
                                            | (np.asarray(model.A_C) != 0)),
                        pattern_w=_pattern(np.asarray(model.W) != 0))
    if shape not in _KERNELS:
        _KERNELS[shape] = _build(shape, hook)
    return _KERNELS[shape], hook


def _pattern(nonzero: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """Per row, the columns of ``nonzero`` (bool, 2-D) that are True."""
    return tuple(tuple(int(k) for k in np.flatnonzero(row)) for row in nonzero)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def advance(model: EnsembleModel, integrator: str | Integrator, state: EnsembleState,
            records: Records, profiles: ProfileGrid, *, steps: int, dt: float,
            hook: TrackHook | None = None) -> None:
    """Advance ``state`` by ``steps`` steps of ``dt`` [s] in place with the Taichi kernel.

    Same arguments and results as :func:`taichi_rail.reference.advance` (to round-off).
    Call it repeatedly (segments) to show progress: segmenting does not change the result.
    The arrays of ``state``, ``records`` and ``profiles`` must be C-contiguous float64
    (they are when built by this package); they are updated in place.
    """
    if steps <= 0:
        return
    kernel, hook = kernel_for(model, integrator, hook, profiles.flat_wheels(model.n_w))
    keep = records.history.shape[0] if records.history.shape[1] else 0
    hist = records.history if keep else np.zeros((1, 1, model.n_w))  # kernel needs an array
    for name, arr in (("state.y", state.y), ("state.v", state.v), ("state.a_prev", state.a_prev),
                      ("state.force", state.force), ("records.stats", records.stats),
                      ("records.history", hist), ("profiles.values", profiles.values)):
        if arr.dtype != np.float64 or not arr.flags.c_contiguous:
            raise ValueError(f"{name} must be a C-contiguous float64 array")
    R = state.y.shape[0]
    if profiles.values.shape[0] != R or records.stats.shape[0] != R:
        raise ValueError(f"state, profiles and records must have the same realisations: "
                         f"{R}, {profiles.values.shape[0]}, {records.stats.shape[0]}")
    profiles.check_covers(model, (state.step + steps) * dt)
    # RK4 stage buffers of the track columns (stage displacement, velocity, acceleration and
    # the two weighted sums), (R, n) each; one column when there is no track
    width = model.n if model.n_t else 1
    ys, vs, acc, sy, sv = (np.zeros((R, width)) for _ in range(5))
    ta, tb, tc, td, tv, tix, trl = hook.params(model, R)
    if getattr(state, "support", None) is not None:
        trl = _f64(state.support)
    ts = records.track
    if ts.shape != (R, hook.n_ts) or ts.dtype != np.float64 or not ts.flags.c_contiguous:
        raise ValueError(f"records.track must be a C-contiguous float64 array of shape "
                         f"{(R, hook.n_ts)}, not {ts.shape}")
    fp, fc = profiles.flat_arrays(R, model.n_w)
    if model.n_v:
        AK, AC, gv, W = (_f64(model.A_K), _f64(model.A_C), _f64(model.g_v), _f64(model.W))
    else:  # moving forces: one idle register DOF (kernels need non-empty arrays)
        AK, AC, gv, W = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, model.n_w))
    kernel(state.y, state.v, state.a_prev, state.force, profiles.values, records.stats, hist,
           ys, vs, acc, sy, sv, AK, AC, gv, W, ta, tb, tc, td, tv, tix, trl, ts, fp, fc,
           _f64(model.wheel_x), _f64(model.static_loads), _f64(model.k_H), _f64(model.delta_s),
           int(state.step), int(steps), float(dt), float(profiles.x0), float(model.speed),
           float(1.0 / profiles.dx), float(model.c_H), int(records.record_from),
           int(records.record_to), float(records.level), int(records.every), int(keep))
    state.step += steps
