"""The kernels' floating-point precision, and where single precision is offered
(docs/architecture.md, "Single precision").

A process runs its kernels in one precision: Taichi types every float literal of a kernel
with the ``default_fp`` it was initialised with, so :func:`taichi_rail.backend.init` takes
the precision and the kernel builder specialises the one kernel for its float type. The
host side (profiles, plans, static equilibrium, statistics from the kernel's records)
stays float64 in both.

``"f32"`` is offered only for the ``(track model, integrator)`` pairs whose σ_P, force
maxima and impact factors ``scripts/f32_errors.py`` measured within :data:`TOLERANCE` of
f64 (:data:`F32_PAIRS`), and for runs of at most :data:`F32_MAX_DISTANCE`: f32's error
grows with the distance run. Everything else is refused with the measured reason
(:func:`f32_refusal`). This module does not import Taichi.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import ModelError

PRECISIONS = ("f64", "f32")
"""Allowed values of ``run.precision`` / ``backend.init(precision=...)``; the first is the
default."""

TOLERANCE = 1e-3
"""Largest relative change against f64 of σ_P, the force maxima and the impact factor for
which f32 is offered."""

F32_PAIRS: frozenset[tuple[str, str]] = frozenset({
    ("rigid", "rk4"),
    ("discrete-masses", "rk4"),
    ("fe-discrete", "rk4"),
})
"""``(track.model, run.integrator)`` pairs run in f32 within :data:`TOLERANCE` of f64
(docs/architecture.md has the measured table)."""

F32_MAX_DISTANCE = 400.0
"""Longest ``run.distance`` [m] offered in f32: the wagon on discrete masses moved σ_P by
3.1e-4 at 400 m, 1.2e-3 at 800 m and 2.8e-3 at 1400 m (docs/architecture.md)."""

REFUSED: dict[tuple[str, str] | str, str] = {
    "newmark": "Newmark's Newton tolerance is below f32 resolution; measured non-finite",
    "zhai": "Zhai: sigma_P moves 3.3e-3 > 1e-3",
    ("beam-fd", "rk4"): "RK4 on beam-fd: sigma_P moves 8.0 > 1e-3",
    ("bridge", "rk4"): "RK4 on the bridge: sigma_P moves 0.38 > 1e-3",
}
"""The measured reason per pair, or per integrator, outside :data:`F32_PAIRS` (the numbers
in full: docs/architecture.md)."""


def check_precision(key: str, value: Any) -> str:
    """``value`` if it is one of :data:`PRECISIONS`, else a :class:`ModelError` naming
    ``key``, the value and the allowed values."""
    if not isinstance(value, str) or value not in PRECISIONS:
        raise ModelError(key, value, f"one of {list(PRECISIONS)}")
    return value


def f32_refusal(track: str, integrator: str, distance: float = 0.0) -> str | None:
    """Why ``track`` with ``integrator`` over ``distance`` [m] is not run in f32, or
    ``None`` if it is (:data:`F32_PAIRS`, :data:`F32_MAX_DISTANCE`)."""
    if (track, integrator) not in F32_PAIRS:
        return REFUSED.get((track, integrator), REFUSED.get(
            integrator, f"{integrator} on {track} is not measured in f32"))
    if distance > F32_MAX_DISTANCE:
        return (f"run.distance {distance:g} m > {F32_MAX_DISTANCE:g} m: f32's error grows "
                "with the distance run (sigma_P moves 1.2e-3 at 800 m)")
    return None


def numpy_dtype(precision: str) -> type[np.floating]:
    """The numpy float type of the kernels' arrays in ``precision``."""
    return np.float32 if check_precision("precision", precision) == "f32" else np.float64


def taichi_type(ti: Any, precision: str) -> Any:
    """The Taichi float type (``ti.f64`` or ``ti.f32``) of ``precision``."""
    return ti.f32 if check_precision("precision", precision) == "f32" else ti.f64
