"""The co-moving track hook: rigid, discrete masses and the FD beam in convected coordinates
(:class:`BandedTrackHook`)."""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from dataclasses import dataclass
from typing import Any

import numpy as np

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


@dataclass
class BandedTrackData(KernelData):
    """The arrays of a co-moving track (one element each where the track has no DOFs).

    Attributes
    ----------
    K: the banded ``M^-1 K`` (n_t, 2 b + 1) [1/s²] (column ``q``: the DOF ``i - b + q``).
    C: the banded ``M^-1 C`` (n_t, 2 b + 1) [1/s].
    weight: the rail displacement under wheel ``j`` is ``weight[j, 0] u[dofs[j, 0]] +
        weight[j, 1] u[dofs[j, 1]]`` (n_w, 2) [-].
    load: the acceleration of DOF ``dofs[j, s]`` per newton of wheel ``j``'s contact force,
        ``load[j, s]`` (n_w, 2) [1/kg].
    gravity: the gravity accelerations of the track DOFs (n_t,) [m/s²].
    dofs: the two track DOFs (state columns) under each wheel (n_w, 2).
    """

    K: np.ndarray = kernel_field("f64", 2)
    C: np.ndarray = kernel_field("f64", 2)
    weight: np.ndarray = kernel_field("f64", 2)
    load: np.ndarray = kernel_field("f64", 2)
    gravity: np.ndarray = kernel_field("f64", 1)
    dofs: np.ndarray = kernel_field("i32", 2)


class BandedTrackHook(TrackHook):
    """Every co-moving track: lumped mass, banded ``M^-1 K`` and ``M^-1 C`` (bandwidth b,
    non-symmetric allowed), a gravity vector and at most two track DOFs per wheel.

    ``rigid`` is ``n_t = 0`` (no track code is generated), ``discrete-masses`` is b = 0 with
    one DOF of weight 1 per wheel, ``beam-fd`` is b = 2 (pentadiagonal stiffness, tridiagonal
    gyroscopic damping) with a wheel between two nodes on two weights. The band loop runs
    over ``2 b + 1`` unrolled offsets; at the two ends the neighbour index is clamped and its
    coefficient is zero in the banded storage (:func:`~taichi_rail.band_storage.to_band`).
    The contact DOF indices are compile-time where the loads are spread and data
    (:attr:`BandedTrackData.dofs`) where the rail is read (the wheel loop may run at run
    time); the weights are data. No track statistics (the rail displacement is per wheel).
    """

    unroll_contact = True  # the rail under a wheel is two loads
    launch_origin = True  # nothing depends on t or X but the profile and the flats' phase
    data_type = BandedTrackData

    # the model is an EnsembleModel (annotated Any: that module names this hook, and an
    # import back would be an import cycle, tests/test_import_graph.py)
    def __init__(self, model: Any) -> None:
        self.n_v, self.n_t, self.band = model.n_v, model.n_t, model.band
        self.n_ts = 1
        self.contact = tuple(tuple(int(i) for i in row) for row in model.contact_index)
        self.key = ("banded", self.n_v, self.n_t, self.band, self.contact)

    def data(self, model: Any, state: Any) -> BandedTrackData:
        if model.n_t == 0:
            z = np.zeros((1, 1))
            return BandedTrackData(K=z, C=z, weight=np.zeros((model.n_w, 2)),
                                   load=np.zeros((model.n_w, 2)), gravity=np.zeros(1),
                                   dofs=np.zeros((1, 1), dtype=np.int32))
        return BandedTrackData(K=f64(model.track_K), C=f64(model.track_C),
                               weight=f64(model.contact_weight), load=f64(model.contact_load),
                               gravity=f64(model.track_g), dofs=i32(model.contact_index))

    def functions(self, ti: Any, pk: Any) -> TrackFunctions:
        nv, nt, b, contact = self.n_v, self.n_t, self.band, self.contact
        nw = len(contact)
        ld, put, add, row, splat = pk.ld, pk.put, pk.add, pk.row, pk.splat

        @ti.func
        def rail(u: ti.template(), r, j, xj, track: ti.template()):
            w = splat(0.0)
            if ti.static(nt > 0):
                w = (track.weight[j, 0] * ld(u, r, ti.max(track.dofs[j, 0], 0))
                     + track.weight[j, 1] * ld(u, r, ti.max(track.dofs[j, 1], 0)))
            return w

        @ti.func
        def accel(u: ti.template(), ud: ti.template(), r, P, xs, track: ti.template(),
                  out: ti.template()):
            if ti.static(nt > 0):
                for i in range(nt):
                    acc = splat(track.gravity[i])
                    for q in ti.static(range(2 * b + 1)):
                        k = ti.max(0, ti.min(nt - 1, i - b + q)) + nv
                        acc = acc - (track.K[i, q] * ld(u, r, k) + track.C[i, q] * ld(ud, r, k))
                    put(out, r, nv + i, acc)
                for j in ti.static(range(nw)):
                    for s in ti.static(range(2)):
                        add(out, r, contact[j][s], track.load[j, s] * row(P, j))

        @ti.func
        def record(u: ti.template(), ud: ti.template(), r, xs, track: ti.template(),
                   ts: ti.template()):
            pass

        @ti.func
        def window(s, dt, c, track: ti.template()):
            return 0

        @ti.func
        def shift(y: ti.template(), v: ti.template(), ap: ti.template(), r,
                  track: ti.template()):
            pass

        return TrackFunctions(rail=rail, accel=accel, record=record, window=window, shift=shift)

    def implicit_functions(self, ti: Any, pk: Any) -> ImplicitTrackFunctions:
        """The implicit step's track functions (:class:`TrackHook`): ``A_t`` is applied by
        its banded factor (``imp.track_factor``) after the explicit accelerations; the
        flexibility and the responses to the contact forces are constant
        (``imp.track_response``: the contact DOFs do not move)."""
        nv, nt, b, contact = self.n_v, self.n_t, self.band, self.contact
        nw = len(contact)
        ld, put, splat = pk.ld, pk.put, pk.splat
        accel = self.built(ti, pk).accel
        solve = factor_solve_function(ti, pk, nv, nt, b)
        L = pk.L

        @ti.func
        def effective(u: ti.template(), ud: ti.template(), r, xs, track: ti.template(),
                      imp: ti.template(), out: ti.template()):
            if ti.static(nt > 0):
                accel(u, ud, r, ti.Matrix.zero(pk.fp, nw, L), xs, track, out)
                solve(out, r, imp.track_factor)

        @ti.func
        def respond(r, w: ti.template(), at, xs, track: ti.template(), imp: ti.template(),
                    out: ti.template()):
            # the precomputed responses Z (imp.track_response[j, n_w + i]): independent
            # multiply-adds, where a second banded solve would be a latency-bound recurrence
            if ti.static(nt > 0):
                for i in range(nt):
                    acc = splat(0.0)
                    for j in ti.static(range(nw)):
                        acc = acc + imp.track_response[j, nw + i] * ld(w, r, at + j)
                    put(out, r, nv + i, acc)

        @ti.func
        def flex(j, k, xs, r, track: ti.template(), imp: ti.template()):
            f = 0.0
            if ti.static(nt > 0):
                f = imp.track_response[j, k]
            return f

        return ImplicitTrackFunctions(effective=effective, respond=respond, flex=flex)
