"""Wheel-rail Hertz contact (thesis eq 2.12, 2.15, 2.16; docs/model.md §1).

Compression ``delta = z_w - u_r - xi - f`` [m] (downward positive displacements). The
nonlinear law carries no tension and allows loss of contact; the linearised law is the
tangent at the static load and carries tension: it is the law the frequency domain assumes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ModelError, check_positive

DEFAULT_C_H = 1.0e11
"""Hertz constant [N/m^1.5] used unless a preset or campaign says otherwise (docs/model.md §4)."""

CONTACT_MODELS = ("hertz", "hertz-linear")


def linear_hertz_stiffness(static_load: float | np.ndarray, c_H: float = DEFAULT_C_H):
    """Tangent stiffness ``k_H = 1.5 c_H^(2/3) P_s^(1/3)`` [N/m] at static load ``P_s`` [N]."""
    return 1.5 * c_H ** (2.0 / 3.0) * np.cbrt(static_load)


def static_compression(static_load: float | np.ndarray, c_H: float = DEFAULT_C_H):
    """Static Hertz compression ``delta_s = (P_s / c_H)^(2/3)`` [m]."""
    return (np.asarray(static_load) / c_H) ** (2.0 / 3.0)


@dataclass(frozen=True)
class HertzContact:
    """Hertz contact law.

    Attributes
    ----------
    c_H: Hertz constant [N/m^1.5].
    linear: ``False`` for the nonlinear law ``P = c_H max(delta, 0)^1.5`` (loss of contact
        allowed), ``True`` for its linearisation about each wheel's static load.
    """

    c_H: float = DEFAULT_C_H
    linear: bool = False

    def __post_init__(self) -> None:
        check_positive("contact.c_H", self.c_H, "N/m^1.5")

    @property
    def model(self) -> str:
        """Campaign name of the law: ``"hertz"`` or ``"hertz-linear"``."""
        return "hertz-linear" if self.linear else "hertz"

    @classmethod
    def from_model(cls, model: str, c_H: float = DEFAULT_C_H) -> HertzContact:
        """Build from a campaign ``contact.model`` name."""
        if model not in CONTACT_MODELS:
            raise ModelError("contact.model", model, f"one of {list(CONTACT_MODELS)}")
        return cls(c_H=c_H, linear=model == "hertz-linear")

    def stiffness(self, static_load: float | np.ndarray):
        """Linearised stiffness ``k_H`` [N/m] at ``static_load`` [N]."""
        return linear_hertz_stiffness(static_load, self.c_H)

    def force(self, delta: np.ndarray, static_load: float | np.ndarray) -> np.ndarray:
        """Contact force [N] at compression ``delta`` [m] (``static_load`` [N] used only by
        the linear law, as ``P_s + k_H (delta - delta_s)``)."""
        delta = np.asarray(delta, dtype=float)
        if self.linear:
            ds = static_compression(static_load, self.c_H)
            return static_load + self.stiffness(static_load) * (delta - ds)
        return self.c_H * np.maximum(delta, 0.0) ** 1.5


SERIES_ITERATIONS = 8
"""Newton iterations of :func:`series_hertz_force` (and of the kernel's twin, a fixed number:
no data-dependent loop). In ``u = sqrt(delta_H)`` the law ``delta = u² + g c_H u³`` depends
on ``ε = g c_H u`` alone; from ``u0 = sqrt(delta)`` Newton reaches round-off (< 4e-16 of
``P``) in 5 iterations for ``ε <= 1``, 7 for ``ε <= 5`` and 8 for ``ε <= 10`` (measured,
tests/taichi_rail/test_interior_flexibility.py). The default ``fe-discrete`` mesh has
``ε`` = 0.47 at the static load mid-element and 1.0 at ten times it
(:data:`SERIES_EPSILON_MAX` bounds what a case may reach)."""

SERIES_EPSILON_MAX = 10.0
"""Largest ``ε = g c_H sqrt(delta_H)`` :data:`SERIES_ITERATIONS` resolve to round-off; a
case whose ``ε`` at ten times its largest static load exceeds it is refused
(:func:`check_series`)."""


def series_hertz_force(delta: np.ndarray, g: np.ndarray, c_H: float) -> np.ndarray:
    """Nonlinear Hertz contact in series with a massless compliance ``g`` [m/N].

    ``P = c_H max(delta_H, 0)^1.5`` with the Hertz compression ``delta_H = delta - g P``:
    Newton on ``h(u) = u² + g c_H u³ - delta = 0`` in ``u = sqrt(delta_H)`` from ``u0 =
    sqrt(max(delta, 0))``, :data:`SERIES_ITERATIONS` times (``h`` is convex and ``h(u0) >=
    0``: the iterates decrease monotonically to the root); ``P = c_H u³``, 0 where ``delta
    <= 0`` (loss of contact).

    Parameters
    ----------
    delta: geometric compressions (wheel - rail - irregularity - flat) [m], any shape.
    g: compliances [m/N], broadcast with ``delta``. c_H: Hertz constant [N/m^1.5].

    Returns
    -------
    Contact forces [N], the broadcast shape.
    """
    d = np.maximum(np.asarray(delta, dtype=float), 0.0)
    a = c_H * np.asarray(g, dtype=float)
    u = np.sqrt(d)
    for _ in range(SERIES_ITERATIONS):
        u2 = u * u
        h = u2 + a * u2 * u - d
        hp = np.maximum(2.0 * u + 3.0 * a * u2, 1e-300)
        u = u - h / hp
    return c_H * u * u * u


def series_linear_force(delta: np.ndarray, g: np.ndarray, static_load: np.ndarray,
                        k_H: np.ndarray, delta_s: np.ndarray) -> np.ndarray:
    """The linearised law in series with ``g`` [m/N]: ``P = P_s + k_H (delta - g P -
    delta_s)``, i.e. ``(P_s + k_H (delta - delta_s)) / (1 + g k_H)`` [N]."""
    return (static_load + k_H * (delta - delta_s)) / (1.0 + g * k_H)


def check_series(g_max: float, static_loads: np.ndarray, c_H: float) -> None:
    """Refuse (``ModelError``) an interior flexibility ``g_max`` [m/N] that takes
    ``ε = g c_H sqrt(delta_H)`` past :data:`SERIES_EPSILON_MAX` at ten times the largest
    static load ``static_loads`` [N] (Hertz constant ``c_H`` [N/m^1.5])."""
    P = 10.0 * float(np.max(static_loads, initial=0.0))
    eps = g_max * c_H * np.sqrt(static_compression(P, c_H))
    if eps > SERIES_EPSILON_MAX:
        raise ModelError("track.interior_flexibility", True,
                         f"a mesh whose interior flexibility ({g_max:.3g} m/N) keeps g c_H "
                         f"sqrt(delta_H) <= {SERIES_EPSILON_MAX:g} at ten times the static "
                         f"load (here {eps:.3g}): refine the mesh")
