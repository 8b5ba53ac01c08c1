"""The kernel's contract: its named argument groups, the track-hook protocol and the
compile-time shape.

Every array argument of the ensemble kernel belongs to a named group, a :class:`KernelData`
dataclass whose fields say what each array is; the builder turns each group into a Taichi
argument pack (``ti.types.argpack``), so the kernel reads ``model.track.K[i, q]`` or
``state.y`` instead of anonymous positional arrays. The groups are :class:`StateData` (what
a step advances), :class:`VehicleData`, :class:`WheelData`, :class:`ExcitationData` (the
kernel's model, with the track's group from its :class:`TrackHook`) and :class:`RecordData`;
the integrator's work arrays are named by the integrator
(:attr:`taichi_rail.integrators.Integrator.work`); the scalars are plain, named kernel
arguments (:class:`KernelScalars`).
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple

import numpy as np

from ..integrators import Integrator
from ..packs import to_packs

KINDS = ("f64", "i32", "pack")
"""Kinds of a kernel field: float or int32 ndarrays, or ``pack``: a per-realisation
float array, public layout ``(R, ...)``, given to the kernel in the pack layout
``(R / L, ..., L)`` of :mod:`taichi_rail.packs`. Scalars are not fields of an argument
pack (:class:`KernelScalars`). The float kinds are float64 on the host; in the kernel they
have the process's float type (``pk.fp``: f64, or f32 for ``run.precision = "f32"``,
:mod:`taichi_rail.precision`), and :class:`~taichi_rail.kernels.builder.EnsembleKernel`
hands an f32 kernel aligned float32 copies."""

def kernel_field(kind: str, ndim: int) -> Any:
    """A :class:`KernelData` field of ``kind`` (:data:`KINDS`) with ``ndim >= 1`` array axes
    (a ``pack`` field counts the axes of its public layout, realisations included)."""
    if kind not in KINDS or ndim < 1:
        raise ValueError(f"kind = {kind!r}, ndim = {ndim!r}: expected one of {list(KINDS)} "
                         "and ndim >= 1")
    return field(metadata={"kind": kind, "ndim": int(ndim)})


@dataclass
class KernelData:
    """A named group of kernel arguments (subclass it, one :func:`kernel_field` per field).

    Array fields must be C-contiguous, of their kind's dtype, with at least one element.
    In the model's groups (vehicle, wheels, track, excitation, implicit) the ``f64`` and
    ``i32`` fields are constants of the launch: they travel in the model's two pools
    (:mod:`taichi_rail.kernels.pool`), and the kernel must not write them. Taichi 1.7.4
    allows a kernel 64 argument elements on the CPU, every array, scalar and argument pack
    counting one: a hook with many small constants groups them in one array with named
    indices (:data:`taichi_rail.kernels.fixed_mesh_hook.X_OFFSET` ...).
    """

    @classmethod
    def taichi_type(cls, ti: Any, pk: Any, *, pooled: bool = False) -> Any:
        """The Taichi argument pack type of the group (``pk``: the pack helpers of
        :func:`taichi_rail.packs.pack_functions`); ``pooled``: without the fields that
        travel in the model's pools (:mod:`taichi_rail.kernels.pool`), ``None`` where no
        field is left."""
        from .pool import POOLED_KINDS

        members = {}
        for f in fields(cls):
            kind, ndim = f.metadata["kind"], f.metadata["ndim"]
            if pooled and kind in POOLED_KINDS:
                continue
            if kind == "pack":
                members[f.name] = pk.pack_array(ndim)
            else:
                members[f.name] = ti.types.ndarray(dtype=pk.fp if kind == "f64" else ti.i32,
                                                   ndim=ndim)
        return ti.types.argpack(**members) if members else None

    def in_packs(self, L: int, *, own_lines: bool = False) -> "KernelData":
        """A copy with every ``pack`` field in the pack layout of ``L`` realisations per
        pack (:func:`taichi_rail.packs.to_packs`, ``own_lines`` for the arrays the kernel
        writes)."""
        return replace(self, **{f.name: to_packs(getattr(self, f.name), L,
                                                 own_lines=own_lines)
                                for f in fields(self) if f.metadata["kind"] == "pack"})

    def argpack(self, T: Any) -> Any:
        """The Taichi argument pack of type ``T`` (:meth:`taichi_type`) holding its
        members' fields."""
        return T(**{name: getattr(self, name) for name in T.members})


@dataclass
class StateData(KernelData):
    """What a step advances (pack layout; the kernel writes them): displacements ``y`` [m],
    velocities ``v`` [m/s], the previous step's accelerations ``a_prev`` [m/s²] (every DOF,
    vehicle then track) and the contact forces ``force`` [N] per wheel."""

    y: np.ndarray = kernel_field("pack", 2)
    v: np.ndarray = kernel_field("pack", 2)
    a_prev: np.ndarray = kernel_field("pack", 2)
    force: np.ndarray = kernel_field("pack", 2)


@dataclass
class VehicleData(KernelData):
    """The vehicle DOFs' equations ``q'' = g - A_K q - A_C q' - W P`` (over every DOF, track
    included): ``A_K = M^-1 K`` (n_v, n) [1/s²], ``A_C = M^-1 C`` (n_v, n) [1/s], ``gravity``
    (n_v,) [m/s²] and ``W`` (n_v, n_w) [1/kg] the contact forces' weights (a zero row of one
    element each without vehicle DOFs)."""

    A_K: np.ndarray = kernel_field("f64", 2)
    A_C: np.ndarray = kernel_field("f64", 2)
    gravity: np.ndarray = kernel_field("f64", 1)
    W: np.ndarray = kernel_field("f64", 2)


@dataclass
class WheelData(KernelData):
    """The wheels and the contact law: ``x`` (n_w,) [m] the wheel positions relative to the
    leading wheel's start position, ``dof`` (n_w,) the DOF each wheel sits on, the static
    loads ``static_load`` (n_w,) [N] and the linearised law's ``k_H`` [N/m] and ``delta_s``
    [m] (n_w,) (Hertz's constant and the speed: :class:`KernelScalars`)."""

    x: np.ndarray = kernel_field("f64", 1)
    dof: np.ndarray = kernel_field("i32", 1)
    static_load: np.ndarray = kernel_field("f64", 1)
    k_H: np.ndarray = kernel_field("f64", 1)
    delta_s: np.ndarray = kernel_field("f64", 1)


@dataclass
class ExcitationData(KernelData):
    """The excitation: the irregularity ``profile`` (R, n_points) [m] on its grid
    (Catmull-Rom; the grid: :class:`KernelScalars`); the wheel flats' ``flat_phase``
    (R, n_w) [m] and ``flat_shape`` (n_w, 5) ``(L, d, period, code, r)`` (zeros: none,
    :class:`~taichi_rail.co_moving_model.ProfileGrid`)."""

    profile: np.ndarray = kernel_field("pack", 2)
    flat_phase: np.ndarray = kernel_field("pack", 2)
    flat_shape: np.ndarray = kernel_field("f64", 2)


@dataclass
class RecordData(KernelData):
    """What the kernel records (:class:`~taichi_rail.records.Records`): the running
    reductions ``stats`` (R, n_w, N_STATS) and the track's running maxima ``track``
    (R, n_ts) (pack layout; the kernel writes them) and the kept contact forces ``history``
    (n_keep, n_hist, n_w) [N] (which steps: :class:`KernelScalars`). ``track`` has one
    column more than the hook's probes (``n_ts + 1``): the time steps the launch completed
    for each realisation, ``-1`` where a loop of the kernel was cut short by the driver
    (lavapipe's shared loop limit: the launcher then runs the steps in shorter launches,
    docs/architecture.md, "GPU backends"). It is a column, not an array of its own: Vulkan
    allows a kernel 64 argument elements, and Newmark's kernel on a fixed mesh uses 64."""

    stats: np.ndarray = kernel_field("pack", 3)
    track: np.ndarray = kernel_field("pack", 2)
    history: np.ndarray = kernel_field("f64", 3)


@dataclass
class ImplicitData(KernelData):
    """The implicit step's constant operators (:class:`~taichi_rail.implicit.
    ImplicitOperators`; kernels of an implicit integrator only): ``vehicle`` ``[H_v | H_v W]``
    (n_v, n_v + n_w), ``ranges`` (n_v, 4) the vehicle DOFs' block and wheel ranges, the
    track's ``track_factor`` (banded factor storage) and ``track_response`` (co-moving: the
    flexibility (n_w, n_w); fixed mesh: ``S_t^-1`` (n_t, n_t)); their meaning for the track
    is its hook's (:meth:`TrackHook.implicit_functions`)."""

    vehicle: np.ndarray = kernel_field("f64", 2)
    ranges: np.ndarray = kernel_field("i32", 2)
    track_factor: np.ndarray = kernel_field("f64", 2)
    track_response: np.ndarray = kernel_field("f64", 2)


@dataclass
class KernelScalars:
    """The kernel's scalar arguments, passed as plain kernel arguments in this order (not
    in argument packs: where their loads sit decides how LLVM's fast-math groups the
    arithmetic, hence the last bits of the results; moved into argument packs they changed
    them by an ulp).

    Attributes
    ----------
    first: the global index of the first step. count: the number of steps. dt: the time
        step [s].
    x0: the track coordinate of the profiles' first grid point minus the leading wheel's
        start position [m]. speed: the vehicle's speed [m/s]. inv_dx: one over the profile
        grid's spacing [1/m]. c_H: Hertz's constant [N/m^1.5].
    record_from, record_to: the recorded steps ``record_from <= s + 1 < record_to``.
    level: the up-crossing level above the static load [N].
    every: the history's decimation [steps]. n_keep: the realisations whose contact forces
        are kept.
    """

    first: int
    count: int
    dt: float
    x0: float
    speed: float
    inv_dx: float
    c_H: float
    record_from: int
    record_to: int
    level: float
    every: int
    n_keep: int

    def arguments(self) -> tuple[Any, ...]:
        """The values in the kernel's order, as ``float`` / ``int``."""
        return tuple(f.type(getattr(self, f.name)) for f in fields(self))


class TrackFunctions(NamedTuple):
    """A hook's five ``@ti.func`` (:meth:`TrackHook.functions`; their signatures there)."""

    rail: Any
    """``rail(u, r, j, xj, track)``: the rail displacement [m] under wheel ``j``."""
    accel: Any
    """``accel(u, ud, r, P, xs, track, out)``: the track DOFs' accelerations [m/s²]."""
    record: Any
    """``record(u, ud, r, xs, track, ts)``: this step's track probes into the maxima."""
    window: Any
    """``window(s, dt, c, track)``: the bays a moving window has advanced at step ``s``."""
    shift: Any
    """``shift(y, v, ap, r, track)``: one advance of the window's track state."""


class ImplicitTrackFunctions(NamedTuple):
    """A hook's three ``@ti.func`` of the implicit step (:meth:`TrackHook.implicit_functions`;
    their signatures there)."""

    effective: Any
    """``effective(u, ud, r, xs, track, imp, out)``: ``A_eff^-1 accel(u, ud, P = 0)``."""
    respond: Any
    """``respond(r, w, at, xs, track, imp, out)``: ``A_eff^-1 M^-1 B P``."""
    flex: Any
    """``flex(j, k, xs, r, track, imp)``: the flexibility between wheels ``j`` and ``k``."""


class TrackHook:
    """How a track model enters the ensemble kernel (the extension contract).

    The DOFs of a pack live in arrays in the pack layout (R / L, n, L) (the state arrays
    and the integrator's work arrays; the track's are the columns ``n_v ... n - 1``). A hook
    is built from a model and provides:

    * ``n_t``: the number of track DOFs, which follow the ``n_v`` vehicle DOFs in the state;
      ``n_ts``: the number of track statistics columns (at least 1);
    * ``key``: a hashable description of everything compile-time about the track (kernels
      are cached by it, so two hooks with the same key must generate the same code);
    * ``data_type``: its :class:`KernelData` subclass, the track's named arrays (the
      kernel's ``model.track``; their meaning is the hook's business) and ``data(model,
      state) -> data_type``, their values for ``model`` and the realisations of ``state``
      (``pack`` fields in the public layout ``(R, ...)``);
    * ``functions(ti, pk) -> TrackFunctions(rail, accel, record, window, shift)``, five
      ``@ti.func``
      written on packs with the helpers ``pk`` of :func:`taichi_rail.packs.pack_functions`
      (``pk.ld(u, r, i)`` is the ``L``-vector of DOF ``i`` of pack ``r``), ``track`` being
      the track's argument pack: ``rail(u, r, j, xj, track)`` the rail displacements [m]
      (``L``-vector) under wheel ``j`` (a run-time int) of pack ``r`` from the array ``u``,
      with ``xj`` [m] the distance of the wheel from the leading wheel's start position
      (shared by the pack); ``accel(u, ud, r, P, xs, track, out)`` writes the track DOFs'
      accelerations [m/s²] into ``out[r, n_v + i, :]`` for displacements ``u``, velocities
      ``ud`` and contact forces ``P`` ((n_w, L) matrix, [N], downward on the rail) with the
      wheels at ``xs`` (length ``n_w``, as ``xj``); ``out`` must not be ``u`` or ``ud``;
      ``record(u, ud, r, xs, track, ts)`` folds this step's track probes into the running
      maxima ``ts[r, :, :]`` (R / L, n_ts, L); ``window(s, dt, c, track)`` the number of
      bays a moving window has advanced at the start of step ``s`` (0 without one) and
      ``shift(y, v, ap, r, track)`` advances the track state of pack ``r`` by one bay (the
      kernel subtracts ``window * window_bay`` from every wheel position given to the hook;
      ``window_bay`` is the hook's attribute, 0 without a window). Follow the Taichi rules
      of :mod:`taichi_rail.packs` (no ``-=`` or unary operations on vectors).

    An implicit integrator (:class:`~taichi_rail.integrators.Newmark`) also needs
    ``implicit_functions(ti, pk) -> ImplicitTrackFunctions(effective, respond, flex)``,
    three ``@ti.func`` with
    ``imp`` the :class:`ImplicitData` pack: ``effective(u, ud, r, xs, track, imp, out)``
    writes the track DOFs' ``A_eff^-1 accel(u, ud, P = 0)`` into ``out``; ``respond(r, w,
    at, xs, track, imp, out)`` writes ``A_eff^-1 M^-1 B P`` (the track DOFs' accelerations
    from the contact forces ``P_j = w[r, at + j]`` alone); ``flex(j, k, xs, r, track, imp)``
    the rail displacement under wheel ``j`` per ``beta dt²`` and per newton at wheel ``k``
    of pack ``r`` ([m/N/s²]: a scalar where the wheels' positions are the pack's, an
    ``L``-vector where a hook moves each realisation's wheels by its own start offset).

    A hook may put a compliance in series with each wheel's contact (a fixed mesh's interior
    flexibility): then ``interior_flexibility`` is true and ``local_function(ti, pk)`` gives
    ``local(r, xj, track)``, the compliance [m/N] (``L``-vector) under a wheel at ``xj``;
    the kernel solves the contact law through it, adds it to the implicit step's
    flexibility and to the recorded rail displacement (``g P``).

    ``launch_origin``: whether an f32 kernel may give each launch an origin of its own
    (a co-moving track: nothing in it depends on the time or the track coordinate;
    :mod:`taichi_rail.kernels.origin`, docs/architecture.md, "Single precision").

    The model names its hook
    (:meth:`~taichi_rail.time_domain_model.TimeDomainModel.track_hook_type`). The kernel
    body (integrator stages, contact law, records) is written once and calls only
    these. :class:`~taichi_rail.kernels.co_moving_hook.BandedTrackHook` serves the co-moving tracks,
    :class:`~taichi_rail.kernels.fixed_mesh_hook.MeshTrackHook` the tracks on a fixed mesh.
    """

    n_t: int
    n_ts: int = 1
    window_bay: float = 0.0
    interior_flexibility: bool = False
    unroll_contact: bool = False
    """Whether the kernel may unroll its wheel loop for a vehicle of few wheels (worth it
    where ``rail`` is cheap; :data:`UNROLL_WHEELS`)."""
    launch_origin: bool = False
    """Whether an f32 kernel may rebase each launch (:mod:`taichi_rail.kernels.origin`)."""
    key: tuple
    data_type: type[KernelData] = KernelData

    def data(self, model: Any, state: Any) -> KernelData:  # pragma: no cover
        raise NotImplementedError

    def functions(self, ti: Any, pk: Any) -> TrackFunctions:  # pragma: no cover
        raise NotImplementedError

    def implicit_functions(self, ti: Any, pk: Any) -> ImplicitTrackFunctions:  # pragma: no cover
        raise NotImplementedError

    def built(self, ti: Any, pk: Any) -> TrackFunctions:
        """:meth:`functions` for the pack helpers ``pk``, built once: the kernel builder and
        the implicit functions share one set of ``@ti.func`` (each set is compiled on its
        own)."""
        cache = self.__dict__.setdefault("_built", {})
        if id(pk) not in cache:
            cache[id(pk)] = (pk, self.functions(ti, pk))  # pk kept: its id is not reused
        return cache[id(pk)][1]


@dataclass(frozen=True)
class KernelShape:
    """The compile-time description of a kernel.

    Attributes
    ----------
    n_v, n_w: vehicle DOFs and wheels.
    track: the hook's key. linear: linearised Hertz. integrator: the
    :class:`~taichi_rail.integrators.Integrator` (frozen, hashable: its parameters, such as
    Zhai's ``psi`` and ``phi``, are compile-time).
    flats: whether any wheel has a wheel flat (the radius reductions are evaluated in the
    contact law; 0 on the wheels without one). new_flats: whether any is a new (chord)
    flat (its code is compiled in only then). prescribed: moving forces (the contact
    forces are the static loads).
    pattern_kc, pattern_w: per vehicle DOF, the columns where ``A_K`` or ``A_C`` is nonzero
    and the wheels where ``W`` is (empty: dense). pack: realisations per lane
    (:mod:`taichi_rail.packs`). pooled: whether the model's constant arrays travel in two
    pools (:func:`taichi_rail.backend.pool_constants`). rows_in_buffer: whether the
    contact forces and wheel positions live in a buffer, not registers
    (:func:`taichi_rail.backend.wheel_rows_in_buffer`).
    """

    n_v: int
    n_w: int
    track: tuple
    linear: bool
    integrator: Integrator
    flats: bool = False
    prescribed: bool = False
    pattern_kc: tuple[tuple[int, ...], ...] = ()
    pattern_w: tuple[tuple[int, ...], ...] = ()
    pack: int = 1
    new_flats: bool = False
    pooled: bool = False
    rows_in_buffer: bool = False


UNROLL_WHEELS = 2
"""Up to this many wheels, on a hook with ``unroll_contact``, the kernel unrolls its loop
over the wheels in the contact law (the flat wagon at L = 8: 5.3e7 unrolled vs 4.9e7
realisation-steps/s); otherwise a run-time loop keeps the compile time down (class-181 on
the bridge at L = 4: 9.3 s cold vs 15 s unrolled; bogie-ch6 on fe-discrete at L = 8: 7.2 s
vs 10.0 s, the same speed)."""


def f64(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous float64 array."""
    return np.ascontiguousarray(a, dtype=np.float64)


def i32(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous int32 array."""
    return np.ascontiguousarray(a, dtype=np.int32)
