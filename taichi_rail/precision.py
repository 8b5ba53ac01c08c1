"""The kernels' floating-point precision, and where single precision is offered
(docs/architecture.md, "Single precision").

A process runs its kernels in one precision: Taichi types every float literal of a kernel
with the ``default_fp`` it was initialised with, so :func:`taichi_rail.backend.init` takes
the precision and the kernel builder specialises the one kernel for its float type. The
host side (profiles, plans, static equilibrium, statistics from the kernel's records)
stays float64 in both.

``"f32"`` is offered only for the ``(track model, integrator)`` pairs whose σ_P, force
maxima and impact factors ``scripts/f32_errors.py`` measured within :data:`TOLERANCE` of
f64 (:data:`F32_PAIRS`), over at most :data:`F32_MAX_STEPS` time steps (the longest runs
measured within). Everything else is refused with the measured reason: the pair when the
campaign loads (:func:`f32_refusal`), the steps when a case is planned
(:func:`f32_steps_refusal`). This module does not import Taichi.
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

F32_MAX_STEPS = 130_000
"""Most time steps of a run offered in f32: the longest runs measured within 1e-3 had
1.06e5 (the quickstart, 1400 m: σ_P 7.6e-5) and 1.33e5 steps (a wheel flat on discrete
masses, 300 m: 2.0e-4); the flat over 1400 m (6.2e5 steps) moved σ_P by 1.05e-3
(docs/architecture.md)."""

REFUSED: dict[tuple[str, str] | str, str] = {
    "newmark": "Newmark's Newton tolerance is below f32 resolution; measured non-finite",
    "zhai": "Zhai: sigma_P moves 1.2e-3 > 1e-3",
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


def f32_refusal(track: str, integrator: str) -> str | None:
    """Why ``track`` with ``integrator`` is not run in f32, or ``None`` if it is
    (:data:`F32_PAIRS`)."""
    if (track, integrator) not in F32_PAIRS:
        return REFUSED.get((track, integrator), REFUSED.get(
            integrator, f"{integrator} on {track} is not measured in f32"))
    return None


def f32_steps_refusal(steps: int) -> str | None:
    """Why a run of ``steps`` time steps is not run in f32, or ``None`` if it is
    (:data:`F32_MAX_STEPS`)."""
    if steps > F32_MAX_STEPS:
        return (f"{steps} time steps > {F32_MAX_STEPS}, the longest f32 runs measured "
                "within 1e-3 (a wheel flat over 6.2e5 steps: sigma_P moves 1.05e-3)")
    return None


def numpy_dtype(precision: str) -> type[np.floating]:
    """The numpy float type of the kernels' arrays in ``precision``."""
    return np.float32 if check_precision("precision", precision) == "f32" else np.float64


def taichi_type(ti: Any, precision: str) -> Any:
    """The Taichi float type (``ti.f64`` or ``ti.f32``) of ``precision``."""
    return ti.f32 if check_precision("precision", precision) == "f32" else ti.f64
