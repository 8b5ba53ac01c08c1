"""The fixed-mesh track hook (:class:`MeshTrackHook`): ``fe-discrete``, the bridge and the
track on a bridge (:mod:`taichi_rail.fixed_mesh_model`)."""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..band_storage import to_band
from .band_solve import factor_solve_function
from .contract import (
    ImplicitTrackFunctions,
    KernelData,
    TrackFunctions,
    TrackHook,
    f64,
    i32,
    kernel_field,
)

X_OFFSET, INV_LENGTH, WINDOW_BAY, K_PAD, C_PAD, K_BALLAST, C_BALLAST = range(7)
"""Entries of :attr:`MeshTrackData.constants`: where the wheels are on the mesh
(``x_lead0 - x_start`` [m], one over the element length [1/m], the bay of a moving window
[m], 1 without one), then the support elements' pad and ballast stiffness and damping
[N/m, N s/m, N/m, N s/m]."""

FLEXIBILITY = 7
"""With an interior flexibility, :attr:`MeshTrackData.constants` has its polynomial's
coefficients (:attr:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh.flexibility_coeffs`,
7) from this entry on (without one the array ends before it)."""

REST, OWN_WEIGHT = range(2)
"""Columns of :attr:`MeshTrackData.dof_values`."""


@dataclass
class MeshTrackData(KernelData):
    """The arrays of a track on a fixed mesh
    (:class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh`).

    Attributes
    ----------
    K, C: the banded stiffness [N/m] and damping [N s/m] (n_t, 2 p + 1).
    cholesky: the banded Cholesky storage of the mass, :meth:`FixedMesh.cholesky_band`.
    dof_values: per track DOF its rest state [m, rad] (the far bay of a moving window) and
        its own-weight load [N], columns :data:`REST` and :data:`OWN_WEIGHT` (n_t, 2).
    shape: element shape functions ``N_k(xi) = sum_q shape[k, q] xi^q`` (4, 4) [-, m].
    moment: the sagging moment ``M(xi) = sum_k (a_k + b_k xi) u_k``, ``(a_k, b_k)`` per row
        (4, 2).
    constants: the mesh's scalars (7,), entries :data:`X_OFFSET` ... :data:`C_BALLAST`; with
        an interior flexibility (14,), its coefficients from :data:`FLEXIBILITY` on.
    recorded: the supports ``recorded[0] <= s < recorded[1]`` whose forces are recorded.
    element_dofs: the element DOFs (n_e, 4), -1 where constrained.
    support_dofs: per support, its rail and sleeper DOFs (n_s, 2).
    probe_dofs, probe_weights: per probe the DOFs (-1: unused) and their weights
        (n_probe, width).
    ballast: per realisation and support the ballast factor (R, n_s) [-] (0: a hung
        sleeper); with random supports the whole support array of
        :class:`~taichi_rail.fixed_mesh_model.SupportLayout` (ballast factors, then pad factors).

    The arrays of supports and probes have one unused row where there are none. Small
    arrays are grouped (``dof_values``, ``moment``, ``constants``): Taichi 1.7.4 allows a
    kernel 64 argument elements on the CPU. Every field but ``ballast`` travels in the
    model's pools (:mod:`taichi_rail.kernels.pool`).
    """

    K: np.ndarray = kernel_field("f64", 2)
    C: np.ndarray = kernel_field("f64", 2)
    cholesky: np.ndarray = kernel_field("f64", 2)
    dof_values: np.ndarray = kernel_field("f64", 2)
    shape: np.ndarray = kernel_field("f64", 2)
    moment: np.ndarray = kernel_field("f64", 2)
    constants: np.ndarray = kernel_field("f64", 1)
    recorded: np.ndarray = kernel_field("i32", 1)
    element_dofs: np.ndarray = kernel_field("i32", 2)
    support_dofs: np.ndarray = kernel_field("i32", 2)
    probe_dofs: np.ndarray = kernel_field("i32", 2)
    probe_weights: np.ndarray = kernel_field("f64", 2)
    ballast: np.ndarray = kernel_field("pack", 2)


class MeshPieces(NamedTuple):
    """The ``@ti.func`` inside :meth:`MeshTrackHook.functions` that the interior flexibility
    and the implicit functions reuse (one set per pack helpers ``pk``: the kernel compiles
    each set on its own)."""

    forces: Any
    """``forces(u, ud, r, track, out)``: every force on the track DOFs but the contact
    loads (own weight, K, C, supports) [N]."""
    load: Any
    """``load(out, r, x, Pj, track)``: adds a contact force's consistent nodal loads."""
    solve: Any
    """``solve(out, r, factor)``: the banded forward and back substitution in place."""
    locate: Any
    """``locate(x, track) -> (element, xi, on)``: where a wheel at ``x`` [m] is."""
    weight: Any
    """``weight(k, e, xi, on, track) -> (dof, N_k)``: element DOF ``k`` and its weight."""
    lanes_locate: Any
    """``lanes_locate(x, r, track)``: :attr:`locate` lane by lane (start offsets)."""
    lanes_dofs: Any
    """``lanes_dofs(k, ev, on, track) -> (dofs, mask)``: :attr:`weight`'s DOFs by lane."""
    shape: Any
    """``shape(k, xi, track)``: the shape function ``N_k(xi)``."""


class MeshTrackHook(TrackHook):
    """A track on a fixed mesh (:class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh`):
    consistent banded mass solved per stage by its banded Cholesky factor, banded linear
    ``K`` and ``C``, the support elements (pads, sleepers' ballast; per-realisation ballast
    factors; no tension with lift-off) in a loop over sleepers, and the contact points moving
    over the mesh through the element shape functions. Arrays: :class:`MeshTrackData`.
    Compile time: n_t, p, n_e, n_s, lift-off, the probes' sizes, the moving window.
    """

    data_type = MeshTrackData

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
        # the interior flexibility in series with the contact (a kernel of its own; without
        # it the key and the code are those of before)
        self.interior_flexibility = bool(getattr(model, "interior_flexibility", False))
        self.flexibility_terms = (0 if m.flexibility_coeffs is None
                                  else int(np.size(m.flexibility_coeffs)))
        if self.interior_flexibility:
            self.key += (("interior", self.flexibility_terms),)
        layout = getattr(model, "supports", None)
        # random supports (SupportLayout): pad factors from column `sequence` on, and on a
        # moving window the support array shifts with the mesh (the launcher copies it back)
        self.pads = bool(layout is not None and layout.pads)
        self.sequence = layout.sequence if layout is not None else self.n_s
        self.mutable_support = bool(layout is not None and self.window_bay > 0)
        # per-realisation start offsets (the support array's last column): every position
        # on the mesh differs across a pack, so the wheels are located lane by lane
        self.offsets = bool(layout is not None and layout.offsets)
        self.offset_column = layout.width - 1 if self.offsets else 0
        if layout is not None:
            self.key += (("supports", self.pads, self.sequence, self.mutable_support,
                          self.offsets),)
        self.n_w = model.n_w

    def data(self, model: Any, state: Any) -> MeshTrackData:
        """The arrays for ``model``; the ballast factors are ``state.support`` where given
        (else 1)."""
        m = model.mesh
        R = state.y.shape[0]
        W = self.width
        support_dofs = np.zeros((max(self.n_s, 1), 2), dtype=np.int32)
        support_dofs[:self.n_s] = m.support_dofs
        probe_dofs = np.full((max(self.n_probe, 1), W), -1, dtype=np.int32)
        probe_weights = np.zeros((max(self.n_probe, 1), W))
        for k, (_, dofs, w) in enumerate(m.probes):
            probe_dofs[k, :len(dofs)] = dofs
            probe_weights[k, :len(w)] = w
        kp, cp, kb, cb = m.support_constants
        constants = [model.x_lead0 - m.x_start, 1.0 / m.element_length,
                     m.window_bay if m.window_bay > 0 else 1.0, kp, cp, kb, cb]
        if self.interior_flexibility:
            constants += [float(c) for c in m.flexibility_coeffs]
        support = getattr(state, "support", None)
        layout = getattr(model, "supports", None)
        if layout is None:
            ballast = np.ones((R, max(self.n_s, 1))) if support is None else f64(support)
        else:  # the kernel reads every column of the layout: check the width
            if support is None:
                support = np.ones((R, layout.width))
                if layout.offsets:
                    support[:, -1] = 0.0
            if np.shape(support) != (R, layout.width):
                raise ValueError(f"state.support must have shape {(R, layout.width)} for "
                                 f"{layout}, not {np.shape(support)}")
            ballast = f64(support)
        return MeshTrackData(
            K=f64(to_band(m.K, self.band)), C=f64(to_band(m.C, self.band)),
            cholesky=f64(m.cholesky_band()),
            dof_values=f64(np.column_stack([m.rest_state, m.gravity])),
            shape=f64(m.shape_coeffs), moment=f64(m.moment_coeffs),
            constants=f64(constants),
            recorded=i32(m.record_sleepers),
            element_dofs=i32(m.element_dofs), support_dofs=support_dofs,
            probe_dofs=probe_dofs, probe_weights=probe_weights, ballast=ballast)

    def functions(self, ti: Any, pk: Any) -> TrackFunctions:
        nv, nt, p, ne, ns = self.n_v, self.n_t, self.band, self.n_e, self.n_s
        nprobe, lift, nw, width = self.n_probe, self.lift_off, self.n_w, self.width
        windowed, wd_dofs = self.window_bay > 0, self.window_dofs
        damped = self.damped
        pads, seq, mutable = self.pads, self.sequence, self.mutable_support
        lanes_, ocol, L = self.offsets, self.offset_column, pk.L
        f64_ = pk.fp  # the kernel's float type (f64, or f32: taichi_rail.precision)
        ld, put, add, splat = pk.ld, pk.put, pk.add, pk.splat

        @ti.func
        def locate(x, track: ti.template()):
            # element (clamped to the mesh), local coordinate and 1.0 / 0.0 for on / off the
            # mesh, branch-free: every wheel's code is unrolled in several places, and
            # selects instead of branches keep the kernel's compile time down. The wheel
            # positions are shared by a pack, so this is scalar code.
            s = (x + track.constants[X_OFFSET]) * track.constants[INV_LENGTH]
            e = ti.cast(ti.floor(s), ti.i32)
            xi = s - ti.cast(e, f64_)
            on = ti.select(e >= 0, ti.select(e < ne, 1.0, 0.0), 0.0)
            return ti.max(0, ti.min(ne - 1, e)), xi, on

        @ti.func
        def weight(k: ti.template(), e, xi, on, track: ti.template()):
            # the element's DOF k (0 where constrained) and its shape-function weight (0
            # there and off the mesh)
            d = track.element_dofs[e, k]
            return ti.max(d, 0), shape(k, xi, track) * ti.select(d >= 0, on, 0.0)

        @ti.func
        def shape(k: ti.template(), xi, track: ti.template()):
            return track.shape[k, 0] + xi * (track.shape[k, 1] + xi * (
                track.shape[k, 2] + xi * track.shape[k, 3]))

        @ti.func
        def lanes_locate(x, r, track: ti.template()):
            # with per-realisation start offsets: lane l's wheel is off[l] further along.
            # Every floating-point operation is on whole L-vectors (the same instructions
            # for every lane, so a realisation's bits do not depend on its lane); only the
            # element indices and the loads are per lane
            off = ld(track.ballast, r, ocol)
            s = (x + off + track.constants[X_OFFSET]) * track.constants[INV_LENGTH]
            ef = ti.floor(s)
            xi = s - ef
            on = ti.select(ef >= 0.0, ti.select(ef < ne * 1.0, 1.0, 0.0), 0.0)
            ev = ti.Vector.zero(ti.i32, L)
            for l in ti.static(range(L)):
                ev[l] = ti.max(0, ti.min(ne - 1, ti.cast(ef[l], ti.i32)))
            return ev, xi, on

        @ti.func
        def lanes_dofs(k: ti.template(), ev, on, track: ti.template()):
            # the element DOF k of every lane (0 where constrained) and its mask (on the
            # mesh, not constrained) as an L-vector
            dv = ti.Vector.zero(ti.i32, L)
            mask = splat(0.0)
            for l in ti.static(range(L)):
                d = track.element_dofs[ev[l], k]
                dv[l] = ti.max(d, 0)
                mask[l] = ti.select(d >= 0, 1.0, 0.0)
            return dv, mask * on

        @ti.func
        def gather(u: ti.template(), r, base, dv):
            g = splat(0.0)
            for l in ti.static(range(L)):
                g[l] = ld(u, r, base + dv[l])[l]
            return g

        @ti.func
        def scatter_add(out: ti.template(), r, base, dv, x):
            # out[r, base + dv[l]][l] += x[l] for every lane, the adds on whole vectors
            g = gather(out, r, base, dv) + x
            for l in ti.static(range(L)):
                v = ld(out, r, base + dv[l])
                v[l] = g[l]
                put(out, r, base + dv[l], v)

        @ti.func
        def rail(u: ti.template(), r, j, xj, track: ti.template()):
            w = splat(0.0)
            if ti.static(lanes_):
                ev, xi, on = lanes_locate(xj, r, track)
                for k in ti.static(range(4)):
                    dv, mask = lanes_dofs(k, ev, on, track)
                    w += shape(k, xi, track) * mask * gather(u, r, nv, dv)
            else:
                e, xi, on = locate(xj, track)
                for k in ti.static(range(4)):
                    d, wk = weight(k, e, xi, on, track)
                    w += wk * ld(u, r, nv + d)
            return w

        @ti.func
        def support(u: ti.template(), ud: ti.template(), r, s, track: ti.template()):
            rd = nv + track.support_dofs[s, 0]
            zd = nv + track.support_dofs[s, 1]
            uz = ld(u, r, zd)
            vz = ld(ud, r, zd)
            dp = ld(u, r, rd) - uz
            fp = track.constants[K_PAD] * dp + track.constants[C_PAD] * (ld(ud, r, rd) - vz)
            if ti.static(pads):  # the same operations as supports.support_element_forces
                fp = ld(track.ballast, r, seq + s) * fp
            factor = ld(track.ballast, r, s)
            fb = factor * (track.constants[K_BALLAST] * uz + track.constants[C_BALLAST] * vz)
            if ti.static(lift):
                # no tension in the ballast; a hung sleeper (factor 0) hangs from its pad,
                # which then carries tension (selects: the realisations of a pack differ)
                fp = ti.select(factor > 0.0, ti.select(dp <= 0.0, 0.0, ti.max(fp, 0.0)), fp)
                fb = ti.select(uz <= 0.0, 0.0, ti.max(fb, 0.0))
            return rd, zd, fp, fb

        solve = factor_solve_function(ti, pk, nv, nt, p)

        @ti.func
        def forces(u: ti.template(), ud: ti.template(), r, track: ti.template(),
                   out: ti.template()):
            # every force on the track DOFs but the contact loads: own weight, K, C, supports
            for i in range(nt):
                acc = splat(track.dof_values[i, OWN_WEIGHT])
                for q in ti.static(range(2 * p + 1)):
                    k = ti.max(0, ti.min(nt - 1, i - p + q)) + nv
                    acc = acc - track.K[i, q] * ld(u, r, k)
                    if ti.static(damped):
                        acc = acc - track.C[i, q] * ld(ud, r, k)
                put(out, r, nv + i, acc)
            if ti.static(ns > 0):
                for s in range(ns):
                    rd, zd, fp, fb = support(u, ud, r, s, track)
                    add(out, r, rd, 0.0 - fp)
                    add(out, r, zd, fp - fb)

        @ti.func
        def load(out: ti.template(), r, x, Pj, track: ti.template()):
            # the consistent nodal loads of a contact force Pj at mesh coordinate x
            if ti.static(lanes_):
                ev, xi, on = lanes_locate(x, r, track)
                for k in ti.static(range(4)):
                    dv, mask = lanes_dofs(k, ev, on, track)
                    scatter_add(out, r, nv, dv, shape(k, xi, track) * mask * Pj)
            else:
                e, xi, on = locate(x, track)
                for k in ti.static(range(4)):
                    d, wk = weight(k, e, xi, on, track)
                    add(out, r, nv + d, wk * Pj)

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, track: ti.template(),
                  out: ti.template()):
            forces(u, ud, r, track, out)
            for j in range(nw):  # a runtime loop: the per-wheel code is not unrolled
                load(out, r, xs[j], pk.row_at(P, j), track)
            # M a = f by the banded Cholesky factor: forward (L z = f), then back (L^T a = z)
            solve(out, r, track.cholesky)

        @ti.func
        def record(u: ti.template(), ud: ti.template(), r, xs, track: ti.template(),
                   ts: ti.template()):
            if ti.static(ns > 0):
                lo = track.recorded[0]
                hi = track.recorded[1]
                pad_max = ld(ts, r, 0)
                ballast_max = ld(ts, r, 1)
                for s in range(lo, hi):
                    rd, zd, fp, fb = support(u, ud, r, s, track)
                    pad_max = ti.max(pad_max, fp)
                    ballast_max = ti.max(ballast_max, fb)
                put(ts, r, 0, pad_max)
                put(ts, r, 1, ballast_max)
            moment_max = ld(ts, r, 2)
            for j in range(nw):
                mom = splat(0.0)
                if ti.static(lanes_):
                    ev, xi, on = lanes_locate(xs[j], r, track)
                    for k in ti.static(range(4)):
                        dv, mask = lanes_dofs(k, ev, on, track)
                        mom += ((track.moment[k, 0] + xi * track.moment[k, 1]) * mask
                                * gather(u, r, nv, dv))
                else:
                    e, xi, on = locate(xs[j], track)
                    mom = splat(0.0)
                    for k in ti.static(range(4)):
                        d = track.element_dofs[e, k]
                        mk = (track.moment[k, 0] + xi * track.moment[k, 1]) * ti.select(
                            d >= 0, on, 0.0)
                        mom += mk * ld(u, r, nv + ti.max(d, 0))
                moment_max = ti.max(moment_max, mom)
            put(ts, r, 2, moment_max)
            for q in ti.static(range(nprobe)):
                val = splat(0.0)
                for k in ti.static(range(width)):
                    d = track.probe_dofs[q, k]
                    if d >= 0:
                        val += track.probe_weights[q, k] * ld(u, r, nv + d)
                put(ts, r, 3 + q, ti.max(ld(ts, r, 3 + q), val))

        @ti.func
        def window(s, dt, c, track: ti.template()):
            k = 0
            if ti.static(windowed):
                k = ti.cast(ti.floor(ti.cast(s, f64_) * (c * dt / track.constants[WINDOW_BAY])
                                     + 1e-9), ti.i32)
            return k

        @ti.func
        def shift(y: ti.template(), v: ti.template(), ap: ti.template(), r,
                  track: ti.template()):
            if ti.static(windowed):
                for i in range(nt - wd_dofs):
                    put(y, r, nv + i, ld(y, r, nv + i + wd_dofs))
                    put(v, r, nv + i, ld(v, r, nv + i + wd_dofs))
                    put(ap, r, nv + i, ld(ap, r, nv + i + wd_dofs))
                for i in range(nt - wd_dofs, nt):
                    put(y, r, nv + i, splat(track.dof_values[i, REST]))
                    put(v, r, nv + i, splat(0.0))
                    put(ap, r, nv + i, splat(0.0))
                if ti.static(mutable):  # SupportLayout.shift: each block one sleeper on
                    for b in ti.static(range(2 if pads else 1)):
                        for i in range(seq - 1):
                            put(track.ballast, r, b * seq + i,
                                ld(track.ballast, r, b * seq + i + 1))

        self.__dict__.setdefault("_pieces", {})[id(pk)] = MeshPieces(
            forces=forces, load=load, solve=solve, locate=locate, weight=weight,
            lanes_locate=lanes_locate, lanes_dofs=lanes_dofs, shape=shape)
        return TrackFunctions(rail=rail, accel=accel, record=record, window=window, shift=shift)

    def local_function(self, ti: Any, pk: Any) -> Any:
        """``local(r, xj, track)``: the interior flexibility ``g`` [m/N] (an ``L``-vector)
        under a wheel at ``xj`` [m] of pack ``r`` (as :meth:`functions`' ``rail``), 0 off
        the mesh: Horner's rule on the coefficients in ``track.constants`` (as
        :meth:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh.flexibility_at`)."""
        cache = self.__dict__.setdefault("_local", {})
        if id(pk) in cache:
            return cache[id(pk)]
        lanes_, nq = self.offsets, self.flexibility_terms
        splat = pk.splat
        self.built(ti, pk)
        pieces = self._pieces[id(pk)]
        locate, lanes_locate = pieces.locate, pieces.lanes_locate

        @ti.func
        def poly(xi, track: ti.template()):
            g = xi * 0.0 + track.constants[FLEXIBILITY + nq - 1]
            for q in ti.static(range(nq - 2, -1, -1)):
                g = track.constants[FLEXIBILITY + q] + xi * g
            return g

        @ti.func
        def local(r, xj, track: ti.template()):
            g = splat(0.0)
            if ti.static(lanes_):
                ev, xi, on = lanes_locate(xj, r, track)
                g = poly(xi, track) * on
            else:
                e, xi, on = locate(xj, track)
                g = splat(poly(xi, track) * on)
            return g

        cache[id(pk)] = local
        return local

    def implicit_functions(self, ti: Any, pk: Any) -> ImplicitTrackFunctions:
        """The implicit step's track functions (:class:`TrackHook`): the forces solved by the
        Cholesky factor of ``S_t`` (``imp.track_factor``) instead of the mass's, and the
        flexibility between two contact points and the response to the contact forces from
        ``S_t^-1`` (``imp.track_response``) and the shape functions where the wheels are."""
        nv, nt, nw = self.n_v, self.n_t, self.n_w
        lanes_, L = self.offsets, pk.L
        put, ld, splat = pk.put, pk.ld, pk.splat
        self.built(ti, pk)  # the pieces below are those of the kernel's own functions
        pieces = self._pieces[id(pk)]
        forces, solve, shape = pieces.forces, pieces.solve, pieces.shape
        locate, weight = pieces.locate, pieces.weight
        lanes_locate, lanes_dofs = pieces.lanes_locate, pieces.lanes_dofs

        @ti.func
        def effective(u: ti.template(), ud: ti.template(), r, xs, track: ti.template(),
                      imp: ti.template(), out: ti.template()):
            forces(u, ud, r, track, out)
            solve(out, r, imp.track_factor)

        @ti.func
        def respond(r, w: ti.template(), at, xs, track: ti.template(), imp: ti.template(),
                    out: ti.template()):
            # S_t^-1 N P from the rows of S_t^-1 of the loaded DOFs (symmetric): independent
            # multiply-adds, where a banded solve would be a latency-bound recurrence
            for i in range(nt):
                put(out, r, nv + i, splat(0.0))
            for j in range(nw):
                if ti.static(lanes_):
                    ev, xi, on = lanes_locate(xs[j], r, track)
                    Pj = ld(w, r, at + j)
                    for k in ti.static(range(4)):
                        dv, mask = lanes_dofs(k, ev, on, track)
                        coef = shape(k, xi, track) * mask * Pj
                        for i in range(nt):
                            tr = splat(0.0)
                            for l in ti.static(range(L)):
                                tr[l] = imp.track_response[dv[l], i]
                            put(out, r, nv + i, ld(out, r, nv + i) + tr * coef)
                else:
                    e, xi, on = locate(xs[j], track)
                    Pj = ld(w, r, at + j)
                    for k in ti.static(range(4)):
                        d, wk = weight(k, e, xi, on, track)
                        coef = wk * Pj
                        for i in range(nt):
                            put(out, r, nv + i,
                                ld(out, r, nv + i) + imp.track_response[d, i] * coef)

        @ti.func
        def flex_at(xa, xb, track: ti.template(), imp: ti.template()):
            ej, xj, onj = locate(xa, track)
            ek, xk, onk = locate(xb, track)
            f = 0.0
            for a in ti.static(range(4)):
                da, wa = weight(a, ej, xj, onj, track)
                for b in ti.static(range(4)):
                    db, wb = weight(b, ek, xk, onk, track)
                    f += wa * wb * imp.track_response[da, db]
            return f

        # a scalar where the pack shares its positions, an L-vector with start offsets
        if lanes_:
            @ti.func
            def flex(j, k, xs, r, track: ti.template(), imp: ti.template()):
                evj, xj, onj = lanes_locate(xs[j], r, track)
                evk, xk, onk = lanes_locate(xs[k], r, track)
                f = splat(0.0)
                for a in ti.static(range(4)):
                    da, ma = lanes_dofs(a, evj, onj, track)
                    wa = shape(a, xj, track) * ma
                    for b in ti.static(range(4)):
                        db, mb = lanes_dofs(b, evk, onk, track)
                        tr = splat(0.0)
                        for l in ti.static(range(L)):
                            tr[l] = imp.track_response[da[l], db[l]]
                        f += wa * (shape(b, xk, track) * mb) * tr
                return f
        else:
            @ti.func
            def flex(j, k, xs, r, track: ti.template(), imp: ti.template()):
                return flex_at(xs[j], xs[k], track, imp)

        return ImplicitTrackFunctions(effective=effective, respond=respond, flex=flex)
