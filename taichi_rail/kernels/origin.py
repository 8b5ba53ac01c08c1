"""A per-launch origin of time and track coordinate for f32 kernels on co-moving tracks
(docs/architecture.md, "Single precision").

The kernel reads the irregularity at ``X = x0 + c t + x_j`` on the profile's grid, with
``t = s dt`` from the global step ``s``. In f32 a coordinate near 1400 m resolves 1.2e-4 m
and a time near 35 s 3.8e-6 s, so a long run reads its profile up to that far off, and σ_P
moved by 2.8e-3 over the quickstart's 1400 m. On a co-moving track (the rail under a wheel
is a DOF, whatever the wheel's position) nothing else in the kernel depends on ``t`` or
``X`` but the wheel flats' phase, so each f32 launch there is given its own origin, in
float64 on the host:

* the step origin ``s0``, a multiple of ``record.every`` below the launch's first step
  (0 for the run's first launch: an integrator may start on step 0, as Zhai's does): the
  kernel runs the steps ``s - s0`` (its time ``(s - s0) dt``), the recorded range and the
  kept history move with it (the history by ``s0 / every`` samples);
* the profile from grid point ``i0`` just behind the rearmost wheel to just past the
  leading wheel at the launch's end, with ``x0`` moved by ``c s0 dt - i0 dx``;
* the flat phases moved by ``c s0 dt``, reduced by whole flat periods where the flat has
  already been reached (the flat's code selects on the sign of ``c t - phase``);

and a launch covers at most :data:`LAUNCH_DISTANCE` (:func:`launch_steps`), so every float
the kernel computes from ``t`` and ``X`` stays below about 60 m. The arithmetic of a step
is otherwise the kernel's own, so the results of a launch do not depend on its origin
beyond f32 rounding. f64 kernels and fixed meshes (whose wheel positions are positions on
the mesh) are launched as before.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from .contract import ExcitationData, KernelScalars, RecordData

LAUNCH_DISTANCE = 50.0
"""Longest distance [m] one f32 launch on a co-moving track runs."""

PROFILE_MARGIN = 3
"""Grid points kept beyond the wheels at either end of a launch's profile (the Catmull-Rom
stencil reaches one behind and two ahead of a wheel's interval)."""


def launch_steps(scalars: KernelScalars) -> int:
    """The most steps of one f32 launch on a co-moving track: :data:`LAUNCH_DISTANCE` at
    the speed, at least one record decimation (``every``)."""
    per_step = abs(scalars.speed) * scalars.dt
    if per_step <= 0.0:
        return max(1, scalars.count)
    return max(int(scalars.every), int(LAUNCH_DISTANCE // per_step))


def rebase(scalars: KernelScalars, wheel_x: np.ndarray, excitation: ExcitationData,
           records: RecordData) -> tuple[KernelScalars, ExcitationData, RecordData]:
    """The launch's scalars, excitation and records with the origin of the module doc
    (``excitation`` and ``records``: the host's float64 groups in the pack layout; the
    returned ones hold views or copies of their arrays: slices of the profile and the
    history, moved phases)."""
    every = max(1, int(scalars.every))
    # below the first step, so that a local step 0 is the run's first (Zhai starts there)
    s0 = ((int(scalars.first) - 1) // every) * every if scalars.first > 0 else 0
    shift = scalars.speed * s0 * scalars.dt  # [m] travelled by the origin
    dx = 1.0 / scalars.inv_dx
    profile = excitation.profile
    n_points = profile.shape[1]
    end = scalars.first + scalars.count
    rear = scalars.x0 + shift + float(np.min(wheel_x))
    front = scalars.x0 + scalars.speed * end * scalars.dt + float(np.max(wheel_x))
    i0 = max(0, min(n_points - 4, math.floor(rear * scalars.inv_dx) - PROFILE_MARGIN))
    i1 = max(i0 + 4, min(n_points, math.ceil(front * scalars.inv_dx) + PROFILE_MARGIN + 1))
    moved = replace(excitation, profile=profile[:, i0:i1],
                    flat_phase=_flat_phases(excitation, shift))
    local = replace(scalars, first=scalars.first - s0, x0=scalars.x0 + shift - i0 * dx,
                    record_from=scalars.record_from - s0, record_to=scalars.record_to - s0)
    if s0 // every < records.history.shape[1]:
        kept = replace(records, history=records.history[:, s0 // every:, :])
    else:  # past the last kept sample: nothing of this launch is kept
        kept, local = records, replace(local, n_keep=0)
    return local, moved, kept


def _flat_phases(excitation: ExcitationData, shift: float) -> Any:
    """The flat phases (pack layout ``(R / L, n_w, L)``) for an origin ``shift`` [m] along:
    ``phase - shift``, and where that is not positive (the flat reached) its negated
    remainder modulo the flat's period, so that ``c t - phase`` keeps its sign and its value
    modulo the period. Wheels without a flat (period 0) keep ``phase - shift``."""
    phase = excitation.flat_phase - shift
    period = np.asarray(excitation.flat_shape)[:, 2]
    if not np.any(period > 0.0):
        return phase
    p = period[None, :, None]
    reached = (phase <= 0.0) & (p > 0.0)
    reduced = -np.mod(-phase, np.where(p > 0.0, p, 1.0))
    return np.where(reached, reduced, phase)
