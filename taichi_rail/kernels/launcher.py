"""The launcher: :func:`advance` takes the public ``(R, ...)`` arrays, lays them out in
packs, runs the compiled kernel and copies the results back."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np

from ..co_moving_model import EnsembleState, ProfileGrid
from ..implicit import operators
from ..integrators import Integrator, get_integrator
from ..packs import aligned_zeros, check_pack, from_packs, line_columns, padded
from ..records import Records
from ..time_domain_model import TimeDomainModel
from .builder import EnsembleKernel, check_supported, kernel_for
from .contract import (
    ExcitationData,
    ImplicitData,
    KernelScalars,
    RecordData,
    StateData,
    TrackHook,
    VehicleData,
    WheelData,
    f64,
    i32,
)


def advance(model: TimeDomainModel, integrator: str | Integrator, state: EnsembleState,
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
    from .. import backend

    integ = get_integrator(integrator)
    keep = records.history.shape[0] if records.history.shape[1] else 0
    check_supported(model, integ)
    L = backend.pack_size(model.n_w) if pack is None else check_pack(pack)
    kernel, hook = kernel_for(model, integ, hook, profiles.flat_wheels(model.n_w), L,
                              new_flats=profiles.new_flats)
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
    track = hook.data(model, state).in_packs(L)
    ts = records.track
    if ts.shape != (R, hook.n_ts) or ts.dtype != np.float64 or not ts.flags.c_contiguous:
        raise ValueError(f"records.track must be a C-contiguous float64 array of shape "
                         f"{(R, hook.n_ts)}, not {ts.shape}")
    fp, fc = profiles.flat_arrays(R, model.n_w)
    if model.n_v:
        vehicle = VehicleData(A_K=f64(model.A_K), A_C=f64(model.A_C), gravity=f64(model.g_v),
                              W=f64(model.W))
    else:  # moving forces: no vehicle DOFs (the kernel needs non-empty arrays)
        vehicle = VehicleData(A_K=np.zeros((1, 1)), A_C=np.zeros((1, 1)), gravity=np.zeros(1),
                              W=np.zeros((1, model.n_w)))
    wheels = WheelData(x=f64(model.wheel_x), dof=i32(model.wheel_dofs),
                       static_load=f64(model.static_loads), k_H=f64(model.k_H),
                       delta_s=f64(model.delta_s))
    excitation = ExcitationData(profile=profiles.values, flat_phase=fp,
                                flat_shape=fc).in_packs(L)
    # per-realisation arrays in the pack layout (R / L, ..., L); the state and the records
    # are copied back after the call (the arrays the kernel writes fill whole cache lines
    # per pack: no false sharing)
    packed_state = StateData(y=state.y, v=state.v, a_prev=state.a_prev,
                             force=state.force).in_packs(L, own_lines=True)
    # the track's probe maxima and, in one more column, the steps each launch completed
    packed_records = RecordData(stats=records.stats, track=np.hstack([ts, np.zeros((R, 1))]),
                                history=hist).in_packs(L, own_lines=True)
    scalars = KernelScalars(first=state.step, count=steps, dt=dt, x0=profiles.x0,
                            speed=model.speed, inv_dx=1.0 / profiles.dx, c_H=model.c_H,
                            record_from=records.record_from, record_to=records.record_to,
                            level=records.level, every=records.every, n_keep=keep)
    # the integrator's work arrays (stage states, accelerations, Newton's arrays, ...), each
    # padded to whole cache lines per pack like the packed state
    work = {name: aligned_zeros((padded(R, L) // L,
                                 line_columns(integ.work_width(name, model.n, model.n_w), L),
                                 L))
            for name in kernel.work}
    implicit = None
    if integ.implicit:
        ops = operators(model, integ, dt)
        implicit = ImplicitData(vehicle=f64(ops.vehicle), ranges=i32(ops.ranges),
                                track_factor=f64(ops.track_factor),
                                track_response=f64(ops.track_response))
    launches = _Launches(kernel, packed_state, work, vehicle, wheels, track, excitation,
                         packed_records, scalars, implicit)
    launches.run(steps, R, hook.n_ts)
    for packed, public, names in ((packed_state, state, ("y", "v", "a_prev", "force")),
                                  (packed_records, records, ("stats", "track"))):
        for name in names:
            arr = getattr(public, name)
            arr[...] = from_packs(getattr(packed, name), R, arr.shape[1:])
    if getattr(hook, "mutable_support", False) and state.support is not None:
        # random supports on a moving window: the kernel shifted them with the mesh
        state.support[...] = from_packs(track.ballast, R, state.support.shape[1:])
    state.step += steps


_SEGMENTS: dict[int, int] = {}
"""Per compiled kernel (by ``id``), the most steps one launch has run in full on a device
with a shared loop limit (:attr:`taichi_rail.backend.BackendSettings.loop_limit`)."""


class _Launches:
    """The launches of one :func:`advance`: the whole run in one launch, except on a device
    whose driver cuts loops short past a shared limit (lavapipe), where a launch that did
    not complete every step is undone and run again in halves, and the length that worked is
    kept for the kernel's next runs. Segments do not change a result (the kernel's
    arithmetic per step is the same whatever the launch), so neither does this."""

    def __init__(self, kernel: EnsembleKernel, state: StateData, work: dict, vehicle: Any,
                 wheels: Any, track: Any, excitation: Any, records: RecordData,
                 scalars: KernelScalars, implicit: Any) -> None:
        from .. import backend

        self.kernel, self.state, self.work, self.records = kernel, state, work, records
        self.model = (vehicle, wheels, track, excitation)
        self.scalars, self.implicit = scalars, implicit
        self.limited = backend.ensure().loop_limit is not None

    def _launch(self, first: int, count: int) -> None:
        vehicle, wheels, track, excitation = self.model
        self.kernel(self.state, self.work, vehicle, wheels, track, excitation, self.records,
                    replace(self.scalars, first=first, count=count), self.implicit)

    def _written(self) -> list[np.ndarray]:
        # every array a launch writes: state, records, work, a moving window's supports
        out = [getattr(self.state, f.name) for f in fields(self.state)]
        out += [getattr(self.records, f.name) for f in fields(self.records)]
        out += list(self.work.values())
        track = self.model[2]
        out += [getattr(track, f.name) for f in fields(track)
                if f.metadata["kind"] == "pack"]
        return out

    def run(self, steps: int, R: int, n_ts: int) -> None:
        """Run ``steps`` steps from ``scalars.first``; raise if a launch did not complete
        them where that cannot be mended (a device without a loop limit, or one step)."""
        key = id(self.kernel)
        segment = _SEGMENTS.get(key, steps) if self.limited else steps
        cap = self.kernel.launch_cap(self.scalars)  # an f32 kernel's launch origin
        if cap is not None:
            segment = min(segment, cap)
        first, done = self.scalars.first, 0
        while done < steps:
            count = min(segment, steps - done)
            saved = [a.copy() for a in self._written()] if self.limited else None
            self._launch(first + done, count)
            completed = from_packs(self.records.track, R)[:, n_ts]
            if np.all(completed == count):
                done += count
                continue
            if saved is None or count == 1:
                raise RuntimeError(
                    f"the kernel completed {completed.min():g} of {count} steps on some "
                    "realisations: the device or its driver ended the launch early")
            for a, b in zip(self._written(), saved, strict=True):
                a[...] = b
            segment = max(1, count // 2)
            _SEGMENTS[key] = segment
