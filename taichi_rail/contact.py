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
