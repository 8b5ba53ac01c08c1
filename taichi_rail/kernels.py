"""The Taichi ensemble kernel (ARCHITECTURE "The ensemble kernel").

One *pack* of ``L`` realisations per parallel lane (the outermost loop of :func:`advance`'s
kernel), the time loop inside it (:mod:`taichi_rail.packs`: every per-realisation value is
an ``L``-vector, so the CPU runs packed SIMD arithmetic across realisations; ``L = 1`` on
CUDA, 4 on the CPU). Inside the kernel the per-realisation arrays are laid out
``(R / L, ..., L)``; :func:`advance` takes and returns the public ``(R, ...)`` arrays. The
model matrices are passed as small arrays; the shape of the problem (``n_v``, track DOFs
and bandwidth, wheels, which DOFs the wheels sit on, Hertz law, integrator, ``L``) is fixed
at compile time, so the small vehicle matrix-vector products and the band offsets unroll;
the loop over track DOFs does not. A kernel is compiled once per :class:`KernelShape` (and
cached on disk by Taichi).

Tracks plug in through a :class:`TrackHook`: the kernel body is written once and calls the
hook's Taichi functions for the rail displacement at a contact point and for the track
DOFs' accelerations under the contact forces. Every DOF of a pack (vehicle and track)
lives in the pack-layout state arrays and in five (R / L, n, L) RK4 stage buffers, loaded
and stored as ``L``-vectors (L1-resident; the RK4 bookkeeping is one runtime loop over the
DOFs instead of unrolled vehicle code, which keeps the compile time down), so a track may
have hundreds of DOFs; the contact forces of a pack are a register matrix (wheel, pack).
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
from .packs import aligned_zeros, check_pack, from_packs, pack_functions, padded, to_packs
from .records import (
    ABOVE,
    COUNT,
    LOSS,
    MAX,
    MIN,
    RAIL_MAX,
    SUM,
    SUMSQ,
    UPCROSS,
    Records,
)


class TrackHook:
    """How a track model enters the ensemble kernel (the extension contract).

    The DOFs of a pack live in arrays in the pack layout (R / L, n, L) (the state arrays
    and the stage buffers; the track's are the columns ``n_v ... n - 1``). A hook is built
    from a model and provides:

    * ``n_t``: the number of track DOFs, which follow the ``n_v`` vehicle DOFs in the state;
      ``n_ts``: the number of track statistics columns (at least 1);
    * ``key``: a hashable description of everything compile-time about the track (kernels
      are cached by it, so two hooks with the same key must generate the same code);
    * ``params(model, R) -> tuple`` of seven arrays passed to the kernel, in this order:
      four float64 2-D (``ta, tb, tc, td``), one float64 1-D (``tv``), one int32 2-D
      (``tix``) and one float64 (R, m) per-realisation array (``trl``, given to the kernel
      in the pack layout); their meaning is the hook's business (each has at least one
      element);
    * ``functions(ti, pk) -> (rail, accel, record, window, shift)``, five ``@ti.func``
      written on packs with the helpers ``pk`` of :func:`taichi_rail.packs.pack_functions`
      (``pk.ld(u, r, i)`` is the ``L``-vector of DOF ``i`` of pack ``r``):
      ``rail(u, r, j, xj, ta, tb, tc, td, tv, tix, trl)`` the rail displacements [m]
      (``L``-vector) under wheel ``j`` (a run-time int) of pack ``r`` from the array
      ``u``, with ``xj`` [m] the distance of the wheel from the leading wheel's start
      position (shared by the pack); ``accel(u, ud, r, P, xs, ta, ..., trl, out)`` writes
      the track DOFs' accelerations [m/s²] into ``out[r, n_v + i, :]`` for displacements
      ``u``, velocities ``ud`` and contact forces ``P`` ((n_w, L) matrix, [N], downward on
      the rail) with the wheels at ``xs`` (length ``n_w``, as ``xj``); ``out`` must not be
      ``u`` or ``ud``; ``record(u, ud, r, xs, ta, ..., trl, ts)`` folds this step's track
      probes into the running maxima ``ts[r, :, :]`` (R / L, n_ts, L); ``window(s, dt, c,
      td)`` the number of bays a moving window has advanced at the start of step ``s`` (0
      without one) and ``shift(y, v, ap, r, tc)`` advances the track state of pack ``r`` by
      one bay (the kernel subtracts ``window * window_bay`` from every wheel position given
      to the hook; ``window_bay`` is the hook's attribute, 0 without a window). Follow the
      Taichi rules of :mod:`taichi_rail.packs` (no ``-=`` or unary operations on vectors).

    The kernel body (integrator stages, contact law, records) is written once and calls only
    these. :class:`BandedTrackHook` serves the co-moving tracks, :class:`MeshTrackHook` the
    tracks on a fixed mesh.
    """

    n_t: int
    n_ts: int = 1
    window_bay: float = 0.0
    unroll_contact: bool = False
    """Whether the kernel may unroll its wheel loop for a vehicle of few wheels (worth it
    where ``rail`` is cheap; :data:`UNROLL_WHEELS`)."""
    key: tuple

    def params(self, model: Any, R: int) -> tuple[np.ndarray, ...]:  # pragma: no cover
        raise NotImplementedError

    def functions(self, ti: Any, pk: Any) -> tuple[Any, ...]:  # pragma: no cover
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
    The contact DOF indices are compile-time where the loads are spread and data (``tix``)
    where the rail is read (the wheel loop may run at run time); the weights are data.
    Arrays: ``ta`` = the banded ``M^-1 K``, ``tb`` = ``M^-1 C``, ``tc`` = contact weights,
    ``td`` = contact loads, ``tv`` = gravity, ``tix`` = contact DOFs (n_w, 2); no track
    statistics (the rail displacement is per wheel).
    """

    unroll_contact = True  # the rail under a wheel is two loads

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
                _f64(model.contact_load), _f64(model.track_g), _i32(model.contact_index),
                dummy_r)

    def functions(self, ti: Any, pk: Any) -> tuple[Any, ...]:
        nv, nt, b, contact = self.n_v, self.n_t, self.band, self.contact
        nw = len(contact)
        ld, put, add, row, splat = pk.ld, pk.put, pk.add, pk.row, pk.splat

        @ti.func
        def rail(u: ti.template(), r, j, xj, ta: ti.template(),
                 tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                 tix: ti.template(), trl: ti.template()):
            w = splat(0.0)
            if ti.static(nt > 0):  # tix: the contact DOFs (n_w, 2), tc their weights
                w = (tc[j, 0] * ld(u, r, ti.max(tix[j, 0], 0))
                     + tc[j, 1] * ld(u, r, ti.max(tix[j, 1], 0)))
            return w

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, ta: ti.template(),
                  tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                  tix: ti.template(), trl: ti.template(), out: ti.template()):
            if ti.static(nt > 0):
                for i in range(nt):
                    acc = splat(tv[i])
                    for q in ti.static(range(2 * b + 1)):
                        k = ti.max(0, ti.min(nt - 1, i - b + q)) + nv
                        acc = acc - (ta[i, q] * ld(u, r, k) + tb[i, q] * ld(ud, r, k))
                    put(out, r, nv + i, acc)
                for j in ti.static(range(nw)):
                    for s in ti.static(range(2)):
                        add(out, r, contact[j][s], td[j, s] * row(P, j))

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

    def functions(self, ti: Any, pk: Any) -> tuple[Any, ...]:
        nv, nt, p, ne, ns = self.n_v, self.n_t, self.band, self.n_e, self.n_s
        nprobe, lift, nw, width = self.n_probe, self.lift_off, self.n_w, self.width
        windowed, wd_dofs, wrow = self.window_bay > 0, self.window_dofs, 8 + self.n_probe
        damped = self.damped
        f64 = ti.f64
        ld, put, add, splat = pk.ld, pk.put, pk.add, pk.splat

        @ti.func
        def locate(x, td: ti.template()):
            # element (clamped to the mesh), local coordinate and 1.0 / 0.0 for on / off the
            # mesh, branch-free: every wheel's code is unrolled in several places, and
            # selects instead of branches keep the kernel's compile time down. The wheel
            # positions are shared by a pack, so this is scalar code.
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
        def rail(u: ti.template(), r, j, xj, ta: ti.template(),
                 tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                 tix: ti.template(), trl: ti.template()):
            w = splat(0.0)
            e, xi, on = locate(xj, td)
            for k in ti.static(range(4)):
                d, wk = weight(k, e, xi, on, td, tix)
                w += wk * ld(u, r, nv + d)
            return w

        @ti.func
        def support(u: ti.template(), ud: ti.template(), r, s, td: ti.template(),
                    tix: ti.template(), trl: ti.template()):
            rd = nv + tix[ne + s, 0]
            zd = nv + tix[ne + s, 1]
            uz = ld(u, r, zd)
            vz = ld(ud, r, zd)
            dp = ld(u, r, rd) - uz
            fp = td[6, 2] * dp + td[6, 3] * (ld(ud, r, rd) - vz)
            factor = ld(trl, r, s)
            fb = factor * (td[7, 0] * uz + td[7, 1] * vz)
            if ti.static(lift):
                # no tension in the ballast; a hung sleeper (factor 0) hangs from its pad,
                # which then carries tension (selects: the realisations of a pack differ)
                fp = ti.select(factor > 0.0, ti.select(dp <= 0.0, 0.0, ti.max(fp, 0.0)), fp)
                fb = ti.select(uz <= 0.0, 0.0, ti.max(fb, 0.0))
            return rd, zd, fp, fb

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, ta: ti.template(),
                  tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                  tix: ti.template(), trl: ti.template(), out: ti.template()):
            for i in range(nt):
                acc = splat(tv[i])
                for q in ti.static(range(2 * p + 1)):
                    k = ti.max(0, ti.min(nt - 1, i - p + q)) + nv
                    acc = acc - ta[i, q] * ld(u, r, k)
                    if ti.static(damped):
                        acc = acc - tb[i, q] * ld(ud, r, k)
                put(out, r, nv + i, acc)
            if ti.static(ns > 0):
                for s in range(ns):
                    rd, zd, fp, fb = support(u, ud, r, s, td, tix, trl)
                    add(out, r, rd, 0.0 - fp)
                    add(out, r, zd, fp - fb)
            for j in range(nw):  # a runtime loop: the per-wheel code is not unrolled
                e, xi, on = locate(xs[j], td)
                Pj = pk.row_at(P, j)
                for k in ti.static(range(4)):
                    d, wk = weight(k, e, xi, on, td, tix)
                    add(out, r, nv + d, wk * Pj)
            # M a = f by the banded Cholesky factor: forward (L z = f), then back (L^T a = z)
            for i in range(nt):
                acc = ld(out, r, nv + i)
                for q in ti.static(range(p)):
                    acc = acc - tc[i, q] * ld(out, r, nv + ti.max(0, i - p + q))
                put(out, r, nv + i, acc * tc[i, p])
            for ii in range(nt):
                i = nt - 1 - ii
                acc = ld(out, r, nv + i)
                for q in ti.static(range(1, p + 1)):
                    acc = acc - tc[i, p + q] * ld(out, r, nv + ti.min(nt - 1, i + q))
                put(out, r, nv + i, acc * tc[i, p])

        @ti.func
        def record(u: ti.template(), ud: ti.template(), r, xs, ta: ti.template(),
                   tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                   tix: ti.template(), trl: ti.template(), ts: ti.template()):
            if ti.static(ns > 0):
                lo = ti.cast(td[7, 2], ti.i32)
                hi = ti.cast(td[7, 3], ti.i32)
                pad_max = ld(ts, r, 0)
                ballast_max = ld(ts, r, 1)
                for s in range(lo, hi):
                    rd, zd, fp, fb = support(u, ud, r, s, td, tix, trl)
                    pad_max = ti.max(pad_max, fp)
                    ballast_max = ti.max(ballast_max, fb)
                put(ts, r, 0, pad_max)
                put(ts, r, 1, ballast_max)
            moment_max = ld(ts, r, 2)
            for j in range(nw):
                e, xi, on = locate(xs[j], td)
                mom = splat(0.0)
                for k in ti.static(range(4)):
                    d = tix[e, k]
                    mk = (td[4, k] + xi * td[5, k]) * ti.select(d >= 0, on, 0.0)
                    mom += mk * ld(u, r, nv + ti.max(d, 0))
                moment_max = ti.max(moment_max, mom)
            put(ts, r, 2, moment_max)
            for q in ti.static(range(nprobe)):
                val = splat(0.0)
                for k in ti.static(range(width)):
                    d = tix[ne + ns + q, k]
                    if d >= 0:
                        val += td[8 + q, k] * ld(u, r, nv + d)
                put(ts, r, 3 + q, ti.max(ld(ts, r, 3 + q), val))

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
                    put(y, r, nv + i, ld(y, r, nv + i + wd_dofs))
                    put(v, r, nv + i, ld(v, r, nv + i + wd_dofs))
                    put(ap, r, nv + i, ld(ap, r, nv + i + wd_dofs))
                for i in range(nt - wd_dofs, nt):
                    put(y, r, nv + i, splat(tc[i, 2 * p + 1]))
                    put(v, r, nv + i, splat(0.0))
                    put(ap, r, nv + i, splat(0.0))

        return rail, accel, record, window, shift


@dataclass(frozen=True)
class KernelShape:
    """The compile-time description of a kernel.

    Attributes
    ----------
    n_v, n_w: vehicle DOFs and wheels.
    track: the hook's key. linear: linearised Hertz. integrator: ``"rk4"`` | ``"zhai"``.
    psi, phi: Zhai's parameters (unused by RK4).
    flats: whether any wheel has a wheel flat (the radius reductions are evaluated in the
    contact law; 0 on the wheels without one). prescribed: moving forces (the contact
    forces are the static loads).
    pattern_kc, pattern_w: per vehicle DOF, the columns where ``A_K`` or ``A_C`` is nonzero
    and the wheels where ``W`` is (empty: dense). pack: realisations per lane
    (:mod:`taichi_rail.packs`).
    """

    n_v: int
    n_w: int
    track: tuple
    linear: bool
    integrator: str
    psi: float = 0.5
    phi: float = 0.5
    flats: bool = False
    prescribed: bool = False
    pattern_kc: tuple[tuple[int, ...], ...] = ()
    pattern_w: tuple[tuple[int, ...], ...] = ()
    pack: int = 1


_KERNELS: dict[KernelShape, Any] = {}

UNROLL_WHEELS = 2
"""Up to this many wheels, on a hook with ``unroll_contact``, the kernel unrolls its loop
over the wheels in the contact law (the flat wagon at L = 8: 5.3e7 unrolled vs 4.9e7
realisation-steps/s); otherwise a run-time loop keeps the compile time down (class-181 on
the bridge at L = 4: 9.3 s cold vs 15 s unrolled; bogie-ch6 on fe-discrete at L = 8: 7.2 s
vs 10.0 s, the same speed)."""


def _build(shape: KernelShape, hook: TrackHook):
    """Compile (lazily, on first call) the kernel for ``shape``."""
    import taichi as ti

    from . import backend

    backend.ensure()
    nw, nt = shape.n_w, hook.n_t
    nv = shape.n_v  # 0 for moving forces
    n = nv + nt
    linear, rk4 = shape.linear, shape.integrator == "rk4"
    prescribed = shape.prescribed
    any_flat = shape.flats
    unroll = hook.unroll_contact and nw <= UNROLL_WHEELS
    pattern_kc, pattern_w = shape.pattern_kc, shape.pattern_w
    if not pattern_kc:  # no pattern given: dense
        pattern_kc = tuple(tuple(range(nv)) for _ in range(nv))
        pattern_w = tuple(tuple(range(nw)) for _ in range(nv))
    psi, phi = shape.psi, shape.phi
    L = shape.pack
    pk = pack_functions(ti, L)
    ld, put, ld4, put4 = pk.ld, pk.put, pk.ld4, pk.put4
    row, set_row, set_row_at = pk.row, pk.set_row, pk.set_row_at
    splat, vsqrt, vcos = pk.splat, pk.vsqrt, pk.vcos
    rail, track_accel, track_record, window, shift = hook.functions(ti, pk)
    wbay = hook.window_bay
    f64 = ti.f64
    nd1 = ti.types.ndarray(dtype=f64, ndim=1)
    nd2 = ti.types.ndarray(dtype=f64, ndim=2)
    nd3 = ti.types.ndarray(dtype=f64, ndim=3)
    ni1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
    ni2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
    pa2, pa3 = pk.pack_array(2), pk.pack_array(3)  # (R / L, n[, m]) of L-vectors

    @ti.func
    def profile_at(prof: ti.template(), p, s):
        # Catmull-Rom, identical to initial_state.catmull_rom; the grid index is the pack's
        npts = prof.shape[1]
        i = ti.max(1, ti.min(ti.cast(ti.floor(s), ti.i32), npts - 3))
        f = s - ti.cast(i, f64)
        p0, p1, p2, p3 = ld(prof, p, i - 1), ld(prof, p, i), ld(prof, p, i + 1), ld(prof, p, i + 2)
        return p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                + f * (3.0 * (p1 - p2) + p3 - p0)))

    @ti.func
    def flat_depth(p, j, t, c, fp: ti.template(), fc: ti.template()):
        # wheel flat radius reduction (defects.wheel_flat_depth): fc[j] = (L, d, 2 pi r);
        # the phase differs across a pack, so a select, not a branch
        x = c * t - ld(fp, p, j)
        sm = x - fc[j, 2] * ti.floor(x / fc[j, 2])
        dip = 0.5 * fc[j, 1] * (1.0 - vcos(2.0 * 3.141592653589793 * sm / fc[j, 0]))
        return ti.select((x >= 0.0) & (sm < fc[j, 0]), dip, 0.0)

    @ti.func
    def contact(u: ti.template(), t, prof: ti.template(), p, wx: ti.template(),
                ps: ti.template(), kh: ti.template(), ds: ti.template(), ta: ti.template(),
                tb: ti.template(), tc: ti.template(), td: ti.template(), tv: ti.template(),
                tix: ti.template(), trl: ti.template(), fp: ti.template(),
                fc: ti.template(), wdof: ti.template(), x0, c, inv_dx, cH, xoff):
        # the contact forces (wheel, pack) for the state u (pack layout, every DOF): a
        # run-time loop over the wheels (the per-wheel code is not unrolled, which bounds
        # the compile time of trains), unrolled for up to UNROLL_WHEELS wheels on a track
        # whose rail is cheap to evaluate (faster). The two loops stay apart: one loop over
        # j = outer * inner + i serving both gave the same forces only to round-off
        # (fast-math contracts it differently), and results are kept bit for bit
        P = ti.Matrix.zero(f64, nw, L)
        if ti.static(unroll):
            for j in ti.static(range(nw)):
                set_row_at(P, j, contact_force(u, t, prof, p, j, wx, ps, kh, ds, ta, tb, tc, td,
                                               tv, tix, trl, fp, fc, wdof, x0, c, inv_dx, cH,
                                               xoff))
        else:
            for j in range(nw):
                set_row_at(P, j, contact_force(u, t, prof, p, j, wx, ps, kh, ds, ta, tb, tc, td,
                                               tv, tix, trl, fp, fc, wdof, x0, c, inv_dx, cH,
                                               xoff))
        return P

    @ti.func
    def contact_force(u: ti.template(), t, prof: ti.template(), p, j, wx: ti.template(),
                      ps: ti.template(), kh: ti.template(), ds: ti.template(),
                      ta: ti.template(), tb: ti.template(), tc: ti.template(),
                      td: ti.template(), tv: ti.template(), tix: ti.template(),
                      trl: ti.template(), fp: ti.template(), fc: ti.template(),
                      wdof: ti.template(), x0, c, inv_dx, cH, xoff):
        # wheel j's contact force [N] on every realisation of pack p (an L-vector)
        Pj = splat(ps[j])
        if ti.static(not prescribed):
            X = x0 + c * t + wx[j]
            d = (ld(u, p, wdof[j]) - profile_at(prof, p, X * inv_dx)
                 - rail(u, p, j, c * t + wx[j] - xoff, ta, tb, tc, td, tv, tix, trl))
            if ti.static(any_flat):  # 0 on the wheels without one (fc[j] = 0)
                d = d - flat_depth(p, j, t, c, fp, fc)
            if ti.static(linear):
                Pj = ps[j] + kh[j] * (d - ds[j])
            else:
                dd = ti.max(d, 0.0)
                Pj = cH * dd * vsqrt(dd)
        return Pj

    @ti.func
    def positions(t, c, wx: ti.template(), xoff):
        xs = ti.Vector.zero(f64, nw)
        for j in ti.static(range(nw)):
            xs[j] = c * t + wx[j] - xoff
        return xs

    @ti.func
    def vehicle_accel(u: ti.template(), ud: ti.template(), p, P, AK: ti.template(),
                      AC: ti.template(), gv: ti.template(), W: ti.template(),
                      out: ti.template()):
        # the vehicle DOFs' accelerations into out[p, 0 ... n_v - 1]. Only the nonzero
        # entries are generated (their pattern is compile-time): a train's vehicles are
        # uncoupled and a diagonal mass puts each contact force on its wheel alone, so a
        # dense unrolling would grow as n_v² and compile for minutes; skipping a zero term
        # changes no bit of the result
        if ti.static(nv > 0):
            for i in ti.static(range(nv)):
                acc = splat(gv[i])
                for k in ti.static(pattern_kc[i]):
                    acc = acc - (AK[i, k] * ld(u, p, k) + AC[i, k] * ld(ud, p, k))
                for j in ti.static(pattern_w[i]):
                    acc = acc - W[i, j] * row(P, j)
                put(out, p, i, acc)

    @ti.func
    def stage(y: ti.template(), v: ti.template(), ys: ti.template(), vs: ti.template(),
              acc: ti.template(), sy: ti.template(), sv: ti.template(), p,
              weight: ti.template(), first: ti.template(), h):
        # RK4 bookkeeping on every DOF (a runtime loop: the vehicle's code is not unrolled
        # per stage): add this stage's (velocity, acceleration) with ``weight`` to the sums
        # (start them on the first stage), then the next stage's state (y + h vs, v + h acc)
        # into (ys, vs)
        for i in range(n):
            vi = ld(vs, p, i)
            ai = ld(acc, p, i)
            if ti.static(first):
                vi = ld(v, p, i)
                put(sy, p, i, vi)
                put(sv, p, i, ai)
            else:
                put(sy, p, i, ld(sy, p, i) + weight * vi)
                put(sv, p, i, ld(sv, p, i) + weight * ai)
            put(vs, p, i, ld(v, p, i) + h * ai)
            put(ys, p, i, ld(y, p, i) + h * vi)

    @ti.func
    def record_wheels(P, y: ti.template(), stats: ti.template(), p, t_next, c, dt, level,
                      ps: ti.template(), wx: ti.template(), xoff, ta: ti.template(),
                      tb: ti.template(), tc: ti.template(), td: ti.template(),
                      tv: ti.template(), tix: ti.template(), trl: ti.template()):
        # the running reductions of every wheel, in place in ``stats`` (pack layout);
        # selects, not branches (this block is unrolled for every wheel)
        for j in ti.static(range(nw)):
            Pj = row(P, j)
            dP = Pj - ps[j]
            put4(stats, p, j, COUNT, ld4(stats, p, j, COUNT) + 1.0)
            put4(stats, p, j, SUM, ld4(stats, p, j, SUM) + dP)
            put4(stats, p, j, SUMSQ, ld4(stats, p, j, SUMSQ) + dP * dP)
            put4(stats, p, j, MAX, ti.max(ld4(stats, p, j, MAX), Pj))
            put4(stats, p, j, MIN, ti.min(ld4(stats, p, j, MIN), Pj))
            put4(stats, p, j, LOSS, ld4(stats, p, j, LOSS) + ti.select(Pj <= 0.0, dt, 0.0))
            above = ti.select(dP > level, 1.0, 0.0)
            was = ld4(stats, p, j, ABOVE)
            put4(stats, p, j, UPCROSS, ld4(stats, p, j, UPCROSS)
                 + ti.select((above == 1.0) & (was == 0.0), 1.0, 0.0))
            put4(stats, p, j, ABOVE, above)
            put4(stats, p, j, RAIL_MAX,
                 ti.max(ld4(stats, p, j, RAIL_MAX),
                        rail(y, p, j, c * t_next + wx[j] - xoff, ta, tb, tc, td, tv, tix,
                             trl)))

    @ti.kernel
    def kernel(y: pa2, v: pa2, ap: pa2, force: pa2, prof: pa2, stats: pa3, hist: nd3,
               ys: pa2, vs: pa2, acc: pa2, sy: pa2, sv: pa2,
               AK: nd2, AC: nd2, gv: nd1, W: nd2, ta: nd2, tb: nd2, tc: nd2, td: nd2,
               tv: nd1, tix: ni2, trl: pa2, ts: pa2, fp: pa2, fc: nd2,
               wx: nd1, ps: nd1, kh: nd1, ds: nd1, wdof: ni1,
               s0: ti.i32, nsteps: ti.i32, dt: f64, x0: f64, c: f64, inv_dx: f64, cH: f64,
               rec_from: ti.i32, rec_to: ti.i32, level: f64, every: ti.i32, n_keep: ti.i32):
        for p in range(y.shape[0]):
            # every DOF of the pack lives in the pack-layout arrays (vector loads and
            # stores, L1-resident); the contact forces in a register matrix (wheel, pack)
            P = ti.Matrix.zero(f64, nw, L)
            for j in ti.static(range(nw)):
                set_row(P, j, ld(force, p, j))
            for k in range(nsteps):
                s = s0 + k
                t = ti.cast(s, f64) * dt
                t_next = ti.cast(s + 1, f64) * dt
                kw = window(s, dt, c, td)
                if kw != window(s - 1, dt, c, td) and s > 0:
                    shift(y, v, ap, p, tc)
                xoff = ti.cast(kw, f64) * wbay
                vehicle_accel(y, v, p, P, AK, AC, gv, W, acc)
                track_accel(y, v, p, P, positions(t, c, wx, xoff), ta, tb, tc, td, tv, tix, trl,
                            acc)
                if ti.static(rk4):
                    h = 0.5 * dt
                    stage(y, v, ys, vs, acc, sy, sv, p, 1.0, True, h)
                    P2 = contact(ys, t + h, prof, p, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                                 trl, fp, fc, wdof, x0, c, inv_dx, cH, xoff)
                    vehicle_accel(ys, vs, p, P2, AK, AC, gv, W, acc)
                    track_accel(ys, vs, p, P2, positions(t + h, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    stage(y, v, ys, vs, acc, sy, sv, p, 2.0, False, h)
                    P3 = contact(ys, t + h, prof, p, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                                 trl, fp, fc, wdof, x0, c, inv_dx, cH, xoff)
                    vehicle_accel(ys, vs, p, P3, AK, AC, gv, W, acc)
                    track_accel(ys, vs, p, P3, positions(t + h, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    stage(y, v, ys, vs, acc, sy, sv, p, 2.0, False, dt)
                    P4 = contact(ys, t_next, prof, p, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                                 trl, fp, fc, wdof, x0, c, inv_dx, cH, xoff)
                    vehicle_accel(ys, vs, p, P4, AK, AC, gv, W, acc)
                    track_accel(ys, vs, p, P4, positions(t_next, c, wx, xoff), ta, tb, tc, td, tv,
                                tix, trl, acc)
                    for i in range(n):
                        put(y, p, i, ld(y, p, i) + (dt / 6.0) * (ld(sy, p, i) + ld(vs, p, i)))
                        put(v, p, i, ld(v, p, i) + (dt / 6.0) * (ld(sv, p, i) + ld(acc, p, i)))
                else:
                    for i in range(n):
                        ai = ld(acc, p, i)
                        if s == 0:
                            put(ap, p, i, ai)
                        api = ld(ap, p, i)
                        put(y, p, i, ld(y, p, i) + dt * ld(v, p, i)
                            + ((0.5 + psi) * dt * dt) * ai - (psi * dt * dt) * api)
                        put(v, p, i, ld(v, p, i) + ((1.0 + phi) * dt) * ai - (phi * dt) * api)
                        put(ap, p, i, ai)
                P = contact(y, t_next, prof, p, wx, ps, kh, ds, ta, tb, tc, td, tv, tix,
                            trl, fp, fc, wdof, x0, c, inv_dx, cH, xoff)
                if s + 1 >= rec_from and s + 1 < rec_to:
                    record_wheels(P, y, stats, p, t_next, c, dt, level, ps, wx, xoff, ta, tb,
                                  tc, td, tv, tix, trl)
                    track_record(y, v, p, positions(t_next, c, wx, xoff), ta, tb, tc, td, tv, tix,
                                 trl, ts)
                if p * L < n_keep and (s + 1) % every == 0:
                    kh_idx = (s + 1) // every - 1
                    if kh_idx < hist.shape[1]:
                        for l in ti.static(range(L)):
                            if p * L + l < n_keep:
                                for j in ti.static(range(nw)):
                                    hist[p * L + l, kh_idx, j] = P[j, l]
            for j in ti.static(range(nw)):
                put(force, p, j, row(P, j))

    return kernel


def kernel_for(model: EnsembleModel, integrator: str | Integrator,
               hook: TrackHook | None = None, flats: tuple[bool, ...] | None = None,
               pack: int | None = None):
    """The (cached) compiled kernel and the hook for ``model`` (an
    :class:`~taichi_rail.initial_state.EnsembleModel` or a
    :class:`~taichi_rail.fixed_mesh.MeshEnsembleModel`) and ``integrator``; ``flats``: which
    wheels carry a wheel flat; ``pack``: realisations per lane (``None``: the backend's,
    :func:`taichi_rail.backend.pack_size`)."""
    from . import backend

    integ = get_integrator(integrator)
    if hook is None:
        hook = MeshTrackHook(model) if hasattr(model, "mesh") else BandedTrackHook(model)
    if pack is None:
        pack = backend.pack_size(model.n_w)
    pack = check_pack(pack)
    shape = KernelShape(n_v=model.n_v, n_w=model.n_w,
                        track=hook.key,
                        linear=model.linear, integrator=integ.name,
                        psi=getattr(integ, "psi", 0.5), phi=getattr(integ, "phi", 0.5),
                        flats=bool(flats is not None and any(flats)),
                        prescribed=bool(getattr(model, "prescribed", False)),
                        pattern_kc=_pattern((np.asarray(model.A_K) != 0)
                                            | (np.asarray(model.A_C) != 0)),
                        pattern_w=_pattern(np.asarray(model.W) != 0), pack=pack)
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
            hook: TrackHook | None = None, pack: int | None = None) -> None:
    """Advance ``state`` by ``steps`` steps of ``dt`` [s] in place with the Taichi kernel.

    Same arguments and results as :func:`taichi_rail.reference.advance` (to round-off).
    Call it repeatedly (segments) to show progress: segmenting does not change the result.
    The arrays of ``state``, ``records`` and ``profiles`` must be C-contiguous float64
    (they are when built by this package); they are updated in place. ``pack``:
    realisations per parallel lane (:mod:`taichi_rail.packs`; ``None``: the backend's
    choice); it changes round-off only, never which realisation gets which result.
    """
    if steps <= 0:
        return
    from . import backend

    L = backend.pack_size(model.n_w) if pack is None else check_pack(pack)
    kernel, hook = kernel_for(model, integrator, hook, profiles.flat_wheels(model.n_w), L)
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
    else:  # moving forces: no vehicle DOFs (the kernel needs non-empty arrays)
        AK, AC, gv, W = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, model.n_w))
    # per-realisation arrays in the pack layout (R / L, ..., L); the state and the records
    # are copied back after the call
    # (the arrays the kernel writes fill whole cache lines per pack: no false sharing)
    written = (("y", state.y), ("v", state.v), ("ap", state.a_prev), ("force", state.force),
               ("stats", records.stats), ("ts", ts))
    packed = {name: to_packs(arr, L, own_lines=True) for name, arr in written}
    prof, trl_p, fp_p = to_packs(profiles.values, L), to_packs(trl, L), to_packs(fp, L)
    # RK4 stage buffers (stage displacement, velocity, acceleration and the two weighted
    # sums) of every DOF, as wide as the packed state
    width = packed["y"].shape[1]
    ys, vs, acc, sy, sv = (aligned_zeros((padded(R, L) // L, width, L)) for _ in range(5))
    kernel(packed["y"], packed["v"], packed["ap"], packed["force"], prof, packed["stats"],
           hist, ys, vs, acc, sy, sv, AK, AC, gv, W, ta, tb, tc, td, tv, tix, trl_p,
           packed["ts"], fp_p, fc,
           _f64(model.wheel_x), _f64(model.static_loads), _f64(model.k_H), _f64(model.delta_s),
           _i32(model.wheel_dofs), int(state.step), int(steps), float(dt), float(profiles.x0),
           float(model.speed), float(1.0 / profiles.dx), float(model.c_H), int(records.record_from),
           int(records.record_to), float(records.level), int(records.every), int(keep))
    for name, arr in written:
        arr[...] = from_packs(packed[name], R, arr.shape[1:])
    state.step += steps

