"""The Taichi ensemble kernel.

One *pack* of ``L`` realisations per parallel lane (the outermost loop of :func:`advance`'s
kernel), the time loop inside it (:mod:`taichi_rail.packs`: every per-realisation value is
an ``L``-vector, so the CPU runs packed SIMD arithmetic across realisations; ``L = 1`` on
CUDA, 4 or 8 on the CPU). Inside the kernel the per-realisation arrays are laid out
``(R / L, ..., L)``; :func:`advance` takes and returns the public ``(R, ...)`` arrays. The
shape of the problem (``n_v``, track DOFs and bandwidth, wheels, which DOFs the wheels sit
on, Hertz law, integrator, ``L``) is fixed at compile time (:class:`KernelShape`): one kernel
body, specialised per shape, compiled once (and cached on disk by Taichi).

The package, by job:

* :mod:`~taichi_rail.kernels.contract`: the kernel's named argument groups
  (:class:`KernelData`: the state, the vehicle, the wheels, the excitation, the records, the
  steps), the track-hook protocol (:class:`TrackHook`) and :class:`KernelShape`;
* :mod:`~taichi_rail.kernels.co_moving_hook`: :class:`BandedTrackHook`, every co-moving track
  (rigid, discrete masses, the FD beam in convected coordinates);
* :mod:`~taichi_rail.kernels.fixed_mesh_hook`: :class:`MeshTrackHook`, the tracks on a fixed mesh;
* :mod:`~taichi_rail.kernels.band_solve`: the banded solve both hooks use;
* :mod:`~taichi_rail.kernels.pool`: the model's constant arrays in two pooled buffers;
* :mod:`~taichi_rail.kernels.builder`: the kernel body and its compile-time
  specialisation (:func:`kernel_for`); the integrator's step is spliced in from
  :meth:`taichi_rail.integrators.Integrator.taichi_step`;
* :mod:`~taichi_rail.kernels.launcher`: :func:`advance`;
* :mod:`~taichi_rail.kernels.cast` and :mod:`~taichi_rail.kernels.origin`: an f32
  kernel's float32 arrays around each launch, and the per-launch origin of time and track
  coordinate on co-moving tracks (``run.precision = "f32"``, :mod:`taichi_rail.precision`;
  docs/architecture.md, "Single precision").

Every DOF of a pack (vehicle and track) lives in the pack-layout state arrays and in the
integrator's work arrays (RK4: five stage buffers), loaded and stored as ``L``-vectors
(L1-resident; the stage bookkeeping is one runtime loop over the DOFs instead of unrolled
vehicle code, which keeps the compile time down), so a track may have hundreds of DOFs; the
contact forces of a pack are a register matrix (wheel, pack). Same update formulas, stage
times and recording rules as :mod:`taichi_rail.reference`. Random numbers are never drawn
here (profiles arrive as arrays). Taichi 1.7.4 workarounds: :mod:`taichi_rail.backend`
(``cache_loop_invariant_global_vars`` off, vector matrices on the CPU) and
:mod:`taichi_rail.packs` (no unary operations or ``-=`` on vectors); argument packs are
never assigned to local variables in Taichi scope (Taichi refuses it): pass them, or their
members, to ``@ti.func`` parameters annotated ``ti.template()``.
"""

from .builder import (
    _KERNELS,
    EnsembleKernel,
    KernelModel,
    build,
    check_supported,
    kernel_for,
    storage_buffers,
)
from .co_moving_hook import BandedTrackData, BandedTrackHook
from .contract import (
    UNROLL_WHEELS,
    ExcitationData,
    KernelData,
    KernelScalars,
    KernelShape,
    RecordData,
    StateData,
    TrackHook,
    VehicleData,
    WheelData,
    kernel_field,
)
from .fixed_mesh_hook import MeshTrackData, MeshTrackHook
from .launcher import advance

__all__ = [
    "check_supported",
    "storage_buffers",
    "UNROLL_WHEELS",
    "BandedTrackData",
    "BandedTrackHook",
    "EnsembleKernel",
    "ExcitationData",
    "KernelData",
    "KernelModel",
    "KernelShape",
    "MeshTrackData",
    "MeshTrackHook",
    "RecordData",
    "StateData",
    "KernelScalars",
    "TrackHook",
    "VehicleData",
    "WheelData",
    "advance",
    "build",
    "kernel_field",
    "kernel_for",
    "_KERNELS",
]
