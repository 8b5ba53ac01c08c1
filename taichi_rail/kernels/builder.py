"""The kernel builder: one ensemble kernel, specialised at compile time per
:class:`~taichi_rail.kernels.contract.KernelShape`.

The kernel body is written once (:func:`build`): the contact law, the vehicle's equations,
the records and the time loop; the track's code comes from its hook
(:class:`~taichi_rail.kernels.contract.TrackHook`) and the step's from the integrator
(:meth:`taichi_rail.integrators.Integrator.taichi_step`), both spliced in as ``@ti.func``.
Everything compile-time (DOF counts, bandwidths, wheels, which DOFs the wheels sit on, the
vehicle matrices' sparsity, Hertz law, integrator, pack size ``L``) is a Python constant
there, so the small vehicle matrix-vector products and the band offsets unroll; the loops
over DOFs do not. A kernel is compiled once per shape (and cached on disk by Taichi).

The float type is the process's (:attr:`taichi_rail.backend.BackendSettings.precision`,
``pk.fp``): the same kernel body compiles for f64 or, with ``run.precision = "f32"``, for
f32; an f32 kernel is handed aligned float32 copies of the host's float64 arrays
(:mod:`taichi_rail.kernels.cast`), and what it writes is copied back.
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

import gc
from dataclasses import fields, replace
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from ..contact import SERIES_ITERATIONS
from ..integrators import Integrator, get_integrator
from ..packs import check_pack, pack_functions
from ..records import (
    ABOVE,
    COUNT,
    LOSS,
    MAX,
    MIN,
    RAIL_MAX,
    SUM,
    SUMSQ,
    UPCROSS,
    UPCROSS_HYSTERESIS,
)
from ..time_domain_model import TimeDomainModel
from .cast import KernelArrays
from .contract import (
    UNROLL_WHEELS,
    ExcitationData,
    ImplicitData,
    KernelScalars,
    KernelShape,
    RecordData,
    StateData,
    TrackHook,
    VehicleData,
    WheelData,
)
from .loop_limit import completed_function
from .origin import launch_steps, rebase
from .pool import MODEL_GROUPS, POOLED_KINDS, PoolLayout
from .wheel_rows import ForceRows, WheelPositions


class EnsembleKernel:
    """An ensemble kernel, compiled per pool layout, and the Taichi types of its argument
    groups.

    Attributes
    ----------
    make: ``make(layout)``, the ``@ti.kernel`` ``kernel(state, work, model, records,
        *scalars)`` (:class:`~taichi_rail.kernels.contract.KernelScalars`) reading the
        model's pooled arrays at the places of
        :class:`~taichi_rail.kernels.pool.PoolLayout` ``layout``.
    types: the argument pack types ``state``, ``work`` (the integrator's work arrays),
        ``model`` (nested: ``vehicle``, ``wheels``, ``track``, ``excitation`` and
        ``implicit``, each with its fields that are not pooled, where it has any, and the
        pools ``pool_f64`` and ``pool_i32``) and ``records``.
    work: the names of the work arrays (:attr:`~taichi_rail.integrators.Integrator.work`).
    pooled: whether the model's constant arrays travel in the pools (else the pools are
        one unused element each, and every array is in its group's pack).
    compiled: the kernels made so far, by layout (one in practice: the layout follows
        from the compile-time shape).
    dtype: the numpy float type of the kernel's arrays (``float64``; ``float32`` in an f32
        process: the arrays are then cast around each launch, :mod:`~taichi_rail.kernels.
        cast`).
    rebase: whether each launch gets an origin of its own (an f32 kernel on a co-moving
        track, :mod:`taichi_rail.kernels.origin`; launches then run at most
        :meth:`launch_cap` steps).
    """

    def __init__(self, make: Any, types: SimpleNamespace, work: tuple[str, ...],
                 pooled: bool, dtype: Any = np.float64, rebase: bool = False) -> None:
        self.make, self.types, self.work, self.pooled = make, types, work, pooled
        self.dtype = np.dtype(dtype)
        self.rebase = bool(rebase)
        self.compiled: dict[PoolLayout, Any] = {}

    def __call__(self, state: StateData, work: dict[str, np.ndarray], vehicle: VehicleData,
                 wheels: WheelData, track: Any, excitation: ExcitationData,
                 records: RecordData, scalars: KernelScalars,
                 implicit: ImplicitData | None = None) -> None:
        """Run the kernel on the groups (pack-layout arrays, updated in place).

        Taichi 1.7.4's launcher keeps the ndarrays of argument packs in a reference cycle
        (a recursive closure holding its list of arrays to set), so they outlive the call
        until the garbage collector finds it: a late collection would hold a second copy of
        every packed array. The collector is therefore paused during the launch (nothing is
        promoted to an old generation meanwhile) and the young generations are collected
        after it (~0.02 ms), which frees them at once.

        An f32 kernel (:attr:`dtype`) runs on aligned float32 copies of the float arrays;
        the state, work and record arrays and the track's per-realisation arrays (a moving
        window shifts its supports) are copied back into the given ones after it.
        """
        if self.dtype != np.float64:
            if self.rebase:  # the launch's own origin (host float64, before the casts)
                scalars, excitation, records = _rebased(scalars, wheels, excitation,
                                                        records)
            cast = KernelArrays(self.dtype)
            groups = [cast.group(g) for g in (state, vehicle, wheels, track, excitation,
                                              records, implicit)]
            work32 = cast.work(work)
            self._launch(*groups[:6], work32, scalars, groups[6])
            cast.copy_back(state, groups[0])
            cast.copy_back(records, groups[5])
            cast.copy_back(track, groups[3], pack_only=True)  # a moving window's supports
            for name, a in work.items():
                a[...] = work32[name]
            return
        self._launch(state, vehicle, wheels, track, excitation, records, work, scalars,
                     implicit)

    def launch_cap(self, scalars: KernelScalars) -> int | None:
        """The most steps one launch may run (``None``: no bound): an f32 kernel on a
        co-moving track, :func:`taichi_rail.kernels.origin.launch_steps`."""
        return launch_steps(scalars) if self.rebase else None

    def _launch(self, state: StateData, vehicle: VehicleData, wheels: WheelData, track: Any,
                excitation: ExcitationData, records: RecordData, work: dict[str, np.ndarray],
                scalars: KernelScalars, implicit: ImplicitData | None) -> None:
        """One launch on arrays of the kernel's dtype (:meth:`__call__`)."""
        import taichi as ti

        T = self.types
        groups = dict(vehicle=vehicle, wheels=wheels, track=track, excitation=excitation,
                      implicit=implicit)
        layout = PoolLayout.of(groups, self.pooled)
        kernel = self.compiled.get(layout)
        if kernel is None:
            kernel = self.compiled[layout] = self.make(layout)
        pool_f64, pool_i32 = layout.pools(groups, self.dtype)
        enabled = gc.isenabled()
        gc.disable()
        try:
            packs = {name: data.argpack(getattr(T, name)) for name, data in groups.items()
                     if data is not None and getattr(T, name, None) is not None}
            model = T.model(pool_f64=pool_f64, pool_i32=pool_i32, **packs)
            # the kept force histories travel in a Taichi ndarray, not as the numpy array:
            # on Vulkan (lavapipe) a fixed mesh's kernel handed the numpy array kept nothing
            # there (copied back: zeros, or another array's values when it was not aligned),
            # while direct stores at constant indices did land; every other numpy argument
            # comes back right. Its values are stored, not computed: no bit changes
            history = ti.ndarray(dtype=T.fp, shape=records.history.shape)
            history.from_numpy(records.history)
            kept = replace(records, history=history)
            kernel(state.argpack(T.state), T.work(**work), model, kept.argpack(T.records),
                   *scalars.arguments())
            records.history[...] = history.to_numpy()
            del model, packs, history, kept
        finally:
            if enabled:
                gc.enable()
        gc.collect(1)


def _rebased(scalars: KernelScalars, wheels: WheelData, excitation: ExcitationData,
             records: RecordData) -> tuple[KernelScalars, ExcitationData, RecordData]:
    """:func:`taichi_rail.kernels.origin.rebase` of a launch."""
    return rebase(scalars, np.asarray(wheels.x), excitation, records)


class KernelModel(NamedTuple):
    """The kernel's model inside Taichi scope (a compile-time bundle, ``ti.static``): the
    argument packs of the vehicle, the wheels, the track and the excitation and the scalars
    of the contact law (:class:`~taichi_rail.kernels.contract.KernelScalars`), passed as one
    ``ti.template()`` parameter to the ``@ti.func`` that need them."""

    vehicle: Any
    wheels: Any
    track: Any
    excitation: Any
    x0: Any
    speed: Any
    inv_dx: Any
    c_H: Any
    implicit: Any = None
    forces: Any = None  # the pack's ForceRows where the kernel keeps its forces in a buffer


_KERNELS: dict[KernelShape, EnsembleKernel] = {}


def build(shape: KernelShape, hook: TrackHook) -> EnsembleKernel:
    """Compile (lazily, on first call) the kernel for ``shape``."""
    import taichi as ti

    from .. import backend

    settings = backend.ensure()
    nw, nt = shape.n_w, hook.n_t
    nv = shape.n_v  # 0 for moving forces
    n = nv + nt
    linear = shape.linear
    prescribed = shape.prescribed
    any_flat = shape.flats
    new_flats = shape.new_flats
    unroll = hook.unroll_contact and nw <= UNROLL_WHEELS
    # forces and positions in a buffer, not registers (SPIR-V with run-time wheel loops:
    # taichi_rail.kernels.wheel_rows)
    buffered = shape.rows_in_buffer
    pattern_kc, pattern_w = shape.pattern_kc, shape.pattern_w
    if not pattern_kc:  # no pattern given: dense
        pattern_kc = tuple(tuple(range(nv)) for _ in range(nv))
        pattern_w = tuple(tuple(range(nw)) for _ in range(nv))
    L = shape.pack
    pk = pack_functions(ti, L, spirv=settings.spirv, fp=settings.float_type(ti))
    ld, put, ld4, put4 = pk.ld, pk.put, pk.ld4, pk.put4
    row, set_row, set_row_at = pk.row, pk.set_row, pk.set_row_at
    splat, vsqrt, vcos = pk.splat, pk.vsqrt, pk.vcos
    track_functions = hook.built(ti, pk)  # contract.TrackFunctions
    rail, track_accel = track_functions.rail, track_functions.accel
    track_record, window, shift = (track_functions.record, track_functions.window,
                                   track_functions.shift)
    # the interior flexibility in series with the Hertz contact (a fixed mesh's option;
    # kernels without it compile exactly the code of before)
    interior = bool(getattr(hook, "interior_flexibility", False)) and not prescribed
    local = hook.local_function(ti, pk) if interior else None
    wbay = hook.window_bay
    f64 = pk.fp  # the kernel's float type: ti.f64, or ti.f32 in an f32 process
    # a positive floor of a Newton step's slope that the float type holds (1e-300 is 0 in
    # f32, which would make 0 / 0 at a zero compression)
    tiny = 1e-300 if f64 == ti.f64 else 1e-30
    integ = shape.integrator
    implicit = integ.implicit
    pooled = shape.pooled
    types = SimpleNamespace(
        state=StateData.taichi_type(ti, pk),
        vehicle=VehicleData.taichi_type(ti, pk, pooled=pooled),
        wheels=WheelData.taichi_type(ti, pk, pooled=pooled),
        track=hook.data_type.taichi_type(ti, pk, pooled=pooled),
        excitation=ExcitationData.taichi_type(ti, pk, pooled=pooled),
        implicit=ImplicitData.taichi_type(ti, pk, pooled=pooled) if implicit else None,
        records=RecordData.taichi_type(ti, pk),
        work=ti.types.argpack(**{name: pk.pack_array(2) for name in integ.work}), fp=f64)
    # nested in one argument pack: Taichi 1.7.4 mixes up the ndarrays of two top-level
    # argument packs that have a member of the same name, not those of nested ones. The
    # model's constant arrays travel in two pools (taichi_rail.kernels.pool: Vulkan binds
    # a bounded number of buffers)
    present = tuple(g for g in MODEL_GROUPS if getattr(types, g) is not None)
    types.model = ti.types.argpack(**{g: getattr(types, g) for g in present},
                                   pool_f64=ti.types.ndarray(dtype=f64, ndim=1),
                                   pool_i32=ti.types.ndarray(dtype=ti.i32, ndim=1))
    top = [*types.state.members, *types.work.members, *types.records.members]
    if len(set(top)) != len(top):
        raise ValueError(f"the state, work and record arrays need distinct names: {top}")
    State, Work, Model, Recording = types.state, types.work, types.model, types.records

    @ti.func
    def profile_at(prof: ti.template(), p, s):
        # Catmull-Rom, identical to co_moving_model.catmull_rom; the grid index is the pack's
        npts = prof.shape[1]
        i = ti.max(1, ti.min(ti.cast(ti.floor(s), ti.i32), npts - 3))
        f = s - ti.cast(i, f64)
        p0, p1, p2, p3 = ld(prof, p, i - 1), ld(prof, p, i), ld(prof, p, i + 1), ld(prof, p, i + 2)
        return p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                + f * (3.0 * (p1 - p2) + p3 - p0)))

    @ti.func
    def flat_depth(p, j, t, c, fp: ti.template(), fc: ti.template()):
        # wheel flat radius reduction (defects.flat_depth_of_rows): fc[j] = (L, d, period,
        # shape code, r) (excitation.flat_shape, defects.FLAT_COLUMNS), fp the phases
        # (excitation.flat_phase); the phase differs across a pack, so a select, not a
        # branch. A new (chord) flat, code 1, exists only in kernels compiled for one
        # (new_flats): without, the worn flat's code is exactly that of before
        x = c * t - ld(fp, p, j)
        sm = x - fc[j, 2] * ti.floor(x / fc[j, 2])
        dip = 0.5 * fc[j, 1] * (1.0 - vcos(2.0 * 3.141592653589793 * sm / fc[j, 0]))
        if ti.static(new_flats):
            if fc[j, 3] == 1.0:  # the same on every lane: a branch
                # defects.new_flat_depth: u = min(s, L - s), f = u^2 / (r + sqrt(r^2 - u^2))
                u = ti.max(ti.min(sm, fc[j, 0] - sm), 0.0)
                dip = u * u / (fc[j, 4] + vsqrt(fc[j, 4] * fc[j, 4] - u * u))
        return ti.select(x >= 0.0, ti.select(sm < fc[j, 0], dip, 0.0), 0.0)

    @ti.func
    def register_contact(model: ti.template(), u: ti.template(), t, p, xoff):
        # the contact forces (wheel, pack) of the state u at time t (the scalars are copied
        # here, outside the wheel loop, as the kernel has always done: where they are
        # loaded decides fast-math's grouping, hence the last bits)
        return contact_forces(u, t, p, model.wheels, model.excitation, model.track, model.x0,
                              model.speed, model.inv_dx, model.c_H, xoff)

    @ti.func
    def buffered_contact(model: ti.template(), u: ti.template(), t, p, xoff):
        # the same forces into the pack's rows of the force buffer (model.forces)
        for j in range(nw):
            set_row_at(model.forces, j, contact_force(
                u, t, p, j, model.wheels, model.excitation, model.track, model.x0,
                model.speed, model.inv_dx, model.c_H, xoff))

    @ti.func
    def contact(model: ti.template(), u: ti.template(), t, p, xoff):
        # the contact forces of the state u at time t: the register matrix, or (buffered)
        # the force rows, written
        if ti.static(buffered):
            buffered_contact(model, u, t, p, xoff)
            return model.forces
        else:
            return register_contact(model, u, t, p, xoff)

    @ti.func
    def contact_forces(u: ti.template(), t, p, wheels: ti.template(),
                       excitation: ti.template(), track: ti.template(), x0, c, inv_dx, cH,
                       xoff):
        # the contact forces (wheel, pack) for the state u (pack layout, every DOF): a
        # run-time loop over the wheels (the per-wheel code is not unrolled, which bounds
        # the compile time of trains), unrolled for up to UNROLL_WHEELS wheels on a track
        # whose rail is cheap to evaluate (faster). The two loops stay apart: one loop over
        # j = outer * inner + i serving both gave the same forces only to round-off
        # (fast-math contracts it differently), and results are kept bit for bit
        P = ti.Matrix.zero(f64, nw, L)
        if ti.static(unroll):
            for j in ti.static(range(nw)):
                set_row_at(P, j, contact_force(u, t, p, j, wheels, excitation, track, x0, c,
                                               inv_dx, cH, xoff))
        else:
            for j in range(nw):
                set_row_at(P, j, contact_force(u, t, p, j, wheels, excitation, track, x0, c,
                                               inv_dx, cH, xoff))
        return P

    @ti.func
    def contact_force(u: ti.template(), t, p, j, wheels: ti.template(),
                      excitation: ti.template(), track: ti.template(), x0, c, inv_dx, cH,
                      xoff):
        # wheel j's contact force [N] on every realisation of pack p (an L-vector)
        Pj = splat(wheels.static_load[j])
        if ti.static(not prescribed):
            d = compression(u, t, p, j, wheels, excitation, track, x0, c, inv_dx, xoff)
            if ti.static(interior):
                Pj = series_force(d, local(p, c * t + wheels.x[j] - xoff, track), j, wheels,
                                  cH)
            else:
                if ti.static(linear):
                    Pj = wheels.static_load[j] + wheels.k_H[j] * (d - wheels.delta_s[j])
                else:
                    dd = ti.max(d, 0.0)
                    Pj = cH * dd * vsqrt(dd)
        return Pj

    @ti.func
    def series_force(d, gj, j, wheels: ti.template(), cH):
        # wheel j's contact force with the compliance gj [m/N] in series with the Hertz
        # spring (contact.series_hertz_force, series_linear_force: the same operations): the
        # linearised law in closed form, the nonlinear one by a fixed number of Newton
        # iterations in u = sqrt(delta_H) (no data-dependent loop)
        Pj = splat(0.0)
        if ti.static(linear):
            Pj = (wheels.static_load[j] + wheels.k_H[j] * (d - wheels.delta_s[j])) / (
                1.0 + gj * wheels.k_H[j])
        else:
            dd = ti.max(d, 0.0)
            a = cH * gj
            w = vsqrt(dd)
            for _ in ti.static(range(SERIES_ITERATIONS)):
                w2 = w * w
                h = w2 + a * w2 * w - dd
                hp = ti.max(2.0 * w + 3.0 * a * w2, tiny)
                w = w - h / hp
            Pj = cH * w * w * w
        return Pj

    @ti.func
    def compression(u: ti.template(), t, p, j, wheels: ti.template(),
                    excitation: ti.template(), track: ti.template(), x0, c, inv_dx, xoff):
        # wheel j's Hertz compression [m] (an L-vector): wheel minus irregularity minus rail
        # (minus the wheel flat's radius reduction)
        X = x0 + c * t + wheels.x[j]
        d = (ld(u, p, wheels.dof[j])
             - profile_at(excitation.profile, p, X * inv_dx)
             - rail(u, p, j, c * t + wheels.x[j] - xoff, track))
        if ti.static(any_flat):  # 0 on the wheels without one (flat_shape[j] = 0)
            d = d - flat_depth(p, j, t, c, excitation.flat_phase, excitation.flat_shape)
        return d

    @ti.func
    def start_forces(force: ti.template(), p, forces: ti.template()):
        # the forces at a launch's start: the register matrix loaded from ``force`` (the
        # state's array), or the buffered rows ``forces`` themselves
        if ti.static(buffered):
            return forces
        else:
            P = ti.Matrix.zero(f64, nw, L)
            for j in ti.static(range(nw)):
                set_row(P, j, ld(force, p, j))
            return P

    @ti.func
    def positions(t, c, wx: ti.template(), xoff):
        # the wheels' positions [m] on the mesh at time t: the register vector, or
        # (buffered) evaluated where read
        if ti.static(buffered):
            return WheelPositions(t, c, wx, xoff)
        else:
            xs = ti.Vector.zero(f64, nw)
            for j in ti.static(range(nw)):
                xs[j] = c * t + wx[j] - xoff
            return xs

    @ti.func
    def vehicle_accel(u: ti.template(), ud: ti.template(), p, P, vehicle: ti.template(),
                      out: ti.template()):
        # the vehicle DOFs' accelerations into out[p, 0 ... n_v - 1]. Only the nonzero
        # entries are generated (their pattern is compile-time): a train's vehicles are
        # uncoupled and a diagonal mass puts each contact force on its wheel alone, so a
        # dense unrolling would grow as n_v² and compile for minutes; skipping a zero term
        # changes no bit of the result
        if ti.static(nv > 0):
            for i in ti.static(range(nv)):
                acc = splat(vehicle.gravity[i])
                for k in ti.static(pattern_kc[i]):
                    acc = acc - (vehicle.A_K[i, k] * ld(u, p, k)
                                 + vehicle.A_C[i, k] * ld(ud, p, k))
                for j in ti.static(pattern_w[i]):
                    acc = acc - vehicle.W[i, j] * row(P, j)
                put(out, p, i, acc)

    @ti.func
    def accel(model: ti.template(), u: ti.template(), ud: ti.template(), p, P, t, xoff,
              out: ti.template()):
        # every DOF's acceleration under the contact forces P at time t: the vehicle's, then
        # the track's (its hook)
        vehicle_accel(u, ud, p, P, model.vehicle, out)
        track_accel(u, ud, p, P, positions(t, model.speed, model.wheels.x, xoff), model.track,
                    out)

    rhs = SimpleNamespace(accel=accel, contact=contact, n_w=nw, prescribed=prescribed)
    if implicit:
        rhs.__dict__.update(_implicit_rhs(ti, pk, hook, nv, nw, linear, compression, positions,
                                          local))
    integrator_step = integ.taichi_step(ti, pk, n, rhs)

    @ti.func
    def record_wheels(P, y: ti.template(), stats: ti.template(), p, t_next, c, dt, level,
                      ps: ti.template(), wx: ti.template(), xoff, track: ti.template()):
        # the running reductions of every wheel, in place in ``stats`` (records.stats, pack
        # layout; ps: the static loads, wx: the wheel positions); selects, not branches.
        # Unrolled over the wheels where the contact law is (few wheels, cheap rail), a
        # run-time loop otherwise (a train's 20 wheels: the same arithmetic per wheel, so
        # the same bits, and seconds less to compile)
        if ti.static(unroll):
            for j in ti.static(range(nw)):
                record_wheel(row(P, j), j, y, stats, p, t_next, c, dt, level, ps, wx, xoff,
                             track)
        else:
            for j in range(nw):
                record_wheel(pk.row_at(P, j), j, y, stats, p, t_next, c, dt, level, ps, wx,
                             xoff, track)

    @ti.func
    def record_wheel(Pj, j, y: ti.template(), stats: ti.template(), p, t_next, c, dt, level,
                     ps: ti.template(), wx: ti.template(), xoff, track: ti.template()):
        dP = Pj - ps[j]
        put4(stats, p, j, COUNT, ld4(stats, p, j, COUNT) + 1.0)
        put4(stats, p, j, SUM, ld4(stats, p, j, SUM) + dP)
        put4(stats, p, j, SUMSQ, ld4(stats, p, j, SUMSQ) + dP * dP)
        put4(stats, p, j, MAX, ti.max(ld4(stats, p, j, MAX), Pj))
        put4(stats, p, j, MIN, ti.min(ld4(stats, p, j, MIN), Pj))
        put4(stats, p, j, LOSS, ld4(stats, p, j, LOSS) + ti.select(Pj <= 0.0, dt, 0.0))
        # above the level, below it by the hysteresis, or (between) as before (records)
        was = ld4(stats, p, j, ABOVE)
        above = ti.select(dP > level, 1.0,
                          ti.select(dP <= level - UPCROSS_HYSTERESIS * ti.abs(ps[j]), 0.0, was))
        put4(stats, p, j, UPCROSS, ld4(stats, p, j, UPCROSS)
             + ti.select(above == 1.0, ti.select(was == 0.0, 1.0, 0.0), 0.0))
        put4(stats, p, j, ABOVE, above)
        if ti.static(interior):  # the rail under the wheel: shape functions plus g P
            xj = c * t_next + wx[j] - xoff
            put4(stats, p, j, RAIL_MAX,
                 ti.max(ld4(stats, p, j, RAIL_MAX),
                        rail(y, p, j, xj, track) + local(p, xj, track) * Pj))
        else:
            put4(stats, p, j, RAIL_MAX,
                 ti.max(ld4(stats, p, j, RAIL_MAX),
                        rail(y, p, j, c * t_next + wx[j] - xoff, track)))

    @ti.func
    def keep_history(history: ti.template(), P, r, k, l: ti.template()):
        # realisation r's contact forces (lane l of P) at history step k. Unrolled over the
        # wheels (stores only: cheap to compile for a train): on Vulkan (lavapipe) a
        # run-time loop over the wheels storing into the history crashed the launch
        for j in ti.static(range(nw)):
            history[r, k, j] = P[j, l]

    completed = completed_function(ti, bool(settings.loop_limit), f64)

    def make(layout: PoolLayout) -> Any:
        """The kernel reading the model's pooled arrays at the places of ``layout``."""

        def group(model_pack, name):
            # the model group ``name`` in Taichi scope (compile time, in ti.static): its
            # pooled arrays and its argument pack's; None for the implicit operators of an
            # explicit kernel
            if name == "implicit" and not implicit:
                return None
            members = getattr(model_pack, name) if name in present else None
            return layout.view(name, members, model_pack.pool_f64, model_pack.pool_i32)

        @ti.kernel
        def kernel(state: State, work: Work, model: Model, records: Recording,
                   first: ti.i32, count: ti.i32, dt: f64, x0: f64, speed: f64, inv_dx: f64,
                   c_H: f64, record_from: ti.i32, record_to: ti.i32, level: f64,
                   every: ti.i32, n_keep: ti.i32):
            for p in range(state.y.shape[0]):
                case = ti.static(KernelModel(group(model, "vehicle"), group(model, "wheels"),
                                             group(model, "track"), group(model, "excitation"),
                                             x0, speed, inv_dx, c_H, group(model, "implicit"),
                                             ForceRows(state.force, p) if buffered else None))
                # every DOF of the pack lives in the pack-layout arrays (vector loads and
                # stores, L1-resident); the contact forces in a register matrix (wheel, pack)
                # or, buffered, in the pack's rows of state.force
                P = start_forces(state.force, p, case.forces)
                ran = 0
                for k in range(count):
                    s = first + k
                    t = ti.cast(s, f64) * dt
                    t_next = ti.cast(s + 1, f64) * dt
                    kw = window(s, dt, speed, case.track)
                    if kw != window(s - 1, dt, speed, case.track) and s > 0:
                        shift(state.y, state.v, state.a_prev, p, case.track)
                    xoff = ti.cast(kw, f64) * wbay
                    integrator_step(case, state, work, p, s, t, t_next, dt, P, xoff)
                    if ti.static(buffered):
                        contact(case, state.y, t_next, p, xoff)
                    else:
                        P = contact(case, state.y, t_next, p, xoff)
                    if s + 1 >= record_from and s + 1 < record_to:
                        record_wheels(P, state.y, records.stats, p, t_next, speed, dt, level,
                                      case.wheels.static_load, case.wheels.x, xoff, case.track)
                        track_record(state.y, state.v, p,
                                     positions(t_next, speed, case.wheels.x, xoff), case.track,
                                     records.track)
                    if p * L < n_keep and (s + 1) % every == 0:
                        kh_idx = (s + 1) // every - 1
                        if kh_idx < records.history.shape[1]:
                            for l in ti.static(range(L)):
                                if p * L + l < n_keep:
                                    keep_history(records.history, P, p * L + l, kh_idx, l)
                    if ti.static(settings.loop_limit):
                        ran = ran + 1
                if ti.static(not buffered):
                    for j in ti.static(range(nw)):
                        put(state.force, p, j, row(P, j))
                put(records.track, p, hook.n_ts, splat(completed(count, ran)))

        return kernel

    return EnsembleKernel(make, types, integ.work, pooled, settings.float_dtype,
                          rebase=settings.precision != "f64" and hook.launch_origin)


def _implicit_rhs(ti: Any, pk: Any, hook: TrackHook, nv: int, nw: int, linear: bool,
                  compression: Any, positions: Any, local: Any = None) -> dict[str, Any]:
    """The right-hand-side functions an implicit integrator needs besides ``accel`` and
    ``contact`` (:meth:`taichi_rail.integrators.Newmark.taichi_step`; ``flexibility``'s
    ``c_d`` is the integrator's scale of it,
    :meth:`~taichi_rail.integrators.Integrator.operator_coefficients`): the vehicle part in
    run-time loops over its DOFs (within each vehicle's block: a train compiles in seconds),
    the track's from its hook (:meth:`TrackHook.implicit_functions`). ``local``: the hook's
    interior flexibility (``local(r, xj, track)`` [m/N]) in series with the contact, added
    to the diagonal of the flexibility (``law`` stays the plain Hertz law of the Hertz
    compression ``delta0 - (F + G) P``), or ``None``."""
    interior = local is not None
    ld, put, splat, vsqrt = pk.ld, pk.put, pk.splat, pk.vsqrt
    implicit_functions = hook.implicit_functions(ti, pk)  # contract.ImplicitTrackFunctions
    track_effective, track_respond, track_flex = (implicit_functions.effective,
                                                  implicit_functions.respond,
                                                  implicit_functions.flex)
    track_accel = hook.built(ti, pk).accel

    @ti.func
    def vehicle_forces(model: ti.template(), u: ti.template(), ud: ti.template(), p, i):
        # vehicle DOF i's ``g - A_K u - A_C u'`` [m/s²], over its block (run-time loops: the
        # kernel's explicit ``accel`` unrolls them, which a train would compile for a minute)
        acc = splat(model.vehicle.gravity[i])
        for k in range(model.implicit.ranges[i, 0], model.implicit.ranges[i, 1]):
            acc = acc - (model.vehicle.A_K[i, k] * ld(u, p, k)
                         + model.vehicle.A_C[i, k] * ld(ud, p, k))
        return acc

    @ti.func
    def accel(model: ti.template(), u: ti.template(), ud: ti.template(), p, P, t, xoff,
              out: ti.template()):
        # every DOF's acceleration under the contact forces P
        if ti.static(nv > 0):
            for i in range(nv):
                acc = vehicle_forces(model, u, ud, p, i)
                for j in range(model.implicit.ranges[i, 2], model.implicit.ranges[i, 3]):
                    acc = acc - model.vehicle.W[i, j] * pk.row_at(P, j)
                put(out, p, i, acc)
        track_accel(u, ud, p, P, positions(t, model.speed, model.wheels.x, xoff), model.track,
                    out)

    @ti.func
    def effective(model: ti.template(), u: ti.template(), ud: ti.template(), p, t, xoff,
                  out: ti.template(), scratch: ti.template()):
        if ti.static(nv > 0):
            for i in range(nv):
                put(scratch, p, i, vehicle_forces(model, u, ud, p, i))
            for i in range(nv):
                acc = splat(0.0)
                for k in range(model.implicit.ranges[i, 0], model.implicit.ranges[i, 1]):
                    acc = acc + model.implicit.vehicle[i, k] * ld(scratch, p, k)
                put(out, p, i, acc)
        track_effective(u, ud, p, positions(t, model.speed, model.wheels.x, xoff), model.track,
                        model.implicit, out)

    @ti.func
    def compressions(model: ti.template(), u: ti.template(), t, p, xoff, w: ti.template(),
                     at):
        for j in range(nw):
            put(w, p, at + j, compression(u, t, p, j, model.wheels, model.excitation,
                                          model.track, model.x0, model.speed, model.inv_dx,
                                          xoff))

    @ti.func
    def law(model: ti.template(), d, j):
        # wheel j's contact force [N] and its slope dP/d delta [N/m] at compressions d
        force = splat(0.0)
        slope = splat(0.0)
        if ti.static(linear):
            force = model.wheels.static_load[j] + model.wheels.k_H[j] * (
                d - model.wheels.delta_s[j])
            slope = splat(model.wheels.k_H[j])
        else:
            dd = ti.max(d, 0.0)
            root = vsqrt(dd)
            force = model.c_H * dd * root
            slope = (1.5 * model.c_H) * root
        return force, slope

    @ti.func
    def flexibility(model: ti.template(), t, xoff, w: ti.template(), p, c_d):
        xs = positions(t, model.speed, model.wheels.x, xoff)
        for j in range(nw):
            for k in range(nw):
                f = track_flex(j, k, xs, p, model.track, model.implicit)
                if ti.static(nv > 0):
                    f += model.implicit.vehicle[model.wheels.dof[j], nv + k]
                if ti.static(interior):
                    fjk = splat(c_d * f)
                    if j == k:
                        fjk = fjk + local(p, xs[j], model.track)
                    put(w, p, j * nw + k, fjk)
                else:
                    put(w, p, j * nw + k, splat(c_d * f))

    @ti.func
    def respond(model: ti.template(), p, t, xoff, w: ti.template(), at, out: ti.template()):
        if ti.static(nv > 0):
            for i in range(nv):
                acc = splat(0.0)
                for j in range(model.implicit.ranges[i, 2], model.implicit.ranges[i, 3]):
                    acc = acc - model.implicit.vehicle[i, nv + j] * ld(w, p, at + j)
                put(out, p, i, acc)
        track_respond(p, w, at, positions(t, model.speed, model.wheels.x, xoff), model.track,
                      model.implicit, out)

    return dict(accel=accel, effective=effective, compressions=compressions, law=law,
                flexibility=flexibility, respond=respond)


def kernel_for(model: TimeDomainModel, integrator: str | Integrator,
               hook: TrackHook | None = None, flats: tuple[bool, ...] | None = None,
               pack: int | None = None, new_flats: bool = False
               ) -> tuple[EnsembleKernel, TrackHook]:
    """The (cached) compiled kernel and the hook for ``model`` (either kind: its
    :meth:`~taichi_rail.time_domain_model.TimeDomainModel.track_hook_type`) and
    ``integrator``; ``flats``: which
    wheels carry a wheel flat; ``pack``: realisations per lane (``None``: the backend's,
    :func:`taichi_rail.backend.pack_size`); ``new_flats``: whether any is a new (chord)
    flat."""
    from .. import backend

    integ = get_integrator(integrator)
    check_supported(model, integ)
    if hook is None:
        hook = model.track_hook_type()(model)
    if pack is None:
        pack = backend.pack_size(model.n_w)
    pack = check_pack(pack)
    shape = KernelShape(n_v=model.n_v, n_w=model.n_w,
                        track=hook.key,
                        linear=model.linear, integrator=integ,
                        flats=bool(flats is not None and any(flats)),
                        new_flats=bool(new_flats and flats is not None and any(flats)),
                        prescribed=bool(model.prescribed),
                        pattern_kc=_pattern((np.asarray(model.A_K) != 0)
                                            | (np.asarray(model.A_C) != 0)),
                        pattern_w=_pattern(np.asarray(model.W) != 0), pack=pack,
                        pooled=backend.pool_constants(),
                        rows_in_buffer=backend.wheel_rows_in_buffer(model.n_w))
    if shape not in _KERNELS:
        _KERNELS[shape] = build(shape, hook)
    return _KERNELS[shape], hook


def _pattern(nonzero: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """Per row, the columns of ``nonzero`` (bool, 2-D) that are True."""
    return tuple(tuple(int(k) for k in np.flatnonzero(row)) for row in nonzero)


TAICHI_BUFFERS = 2
"""Storage buffers Taichi's SPIR-V code may bind besides the kernel's ndarrays (its global
temporaries and the root of its fields), counted by :func:`storage_buffers`."""


def storage_buffers(model: TimeDomainModel, integrator: str | Integrator) -> int:
    """The storage buffers the kernel for ``model`` and ``integrator`` binds at most on
    Vulkan: one per ndarray (the state, work and record arrays, the model groups'
    per-realisation arrays and the two pools of :mod:`taichi_rail.kernels.pool`) and
    :data:`TAICHI_BUFFERS`."""
    integ = get_integrator(integrator)
    track = model.track_hook_type().data_type
    groups = [VehicleData, WheelData, track, ExcitationData]
    if integ.implicit:
        groups.append(ImplicitData)
    own = sum(f.metadata["kind"] not in POOLED_KINDS for g in groups for f in fields(g))
    return (len(fields(StateData)) + len(integ.work) + len(fields(RecordData)) + own + 2
            + TAICHI_BUFFERS)


def check_supported(model: TimeDomainModel, integrator: str | Integrator) -> None:
    """Refuse, with :class:`~taichi_rail.backend.BackendError`, a kernel the device in force
    cannot bind: more storage buffers (:func:`storage_buffers`) than the Vulkan device
    allows a shader (``maxPerStageDescriptorStorageBuffers``; past it Taichi 1.7.4 does not
    refuse, and lavapipe leaves arrays unwritten or crashes)."""
    from .. import backend

    settings = backend.ensure()
    limit = settings.storage_buffers
    needed = storage_buffers(model, integrator)
    if limit is not None and needed > limit:
        raise backend.BackendError(
            f"the kernel of run.integrator = {get_integrator(integrator).name!r} on this "
            f"track binds {needed} storage buffers, and the Vulkan device {settings.device!r} "
            f"allows {limit}: use --arch cpu or a device that allows more")
