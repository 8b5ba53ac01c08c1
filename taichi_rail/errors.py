"""Errors raised for bad model input.

Every error names the offending field, the value it was given and what is allowed, so a
user can fix the input from the message alone.
"""

from __future__ import annotations

from typing import Any


class ModelError(ValueError):
    """A model description holds a value outside what the physics allows.

    Parameters
    ----------
    key:
        Dotted name of the field, e.g. ``"vehicle.k_b"``.
    value:
        The value that was given.
    allowed:
        What would be accepted, in words, e.g. ``"a finite number > 0 [N/m]"``.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{key} = {value!r} is not allowed: expected {allowed}")


def check_positive(key: str, value: Any, unit: str = "", *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (>= 0 with ``allow_zero``).

    Raises
    ------
    ModelError
        Naming ``key``, the value and the allowed range.
    """
    bound = ">= 0" if allow_zero else "> 0"
    allowed = f"a finite number {bound}" + (f" [{unit}]" if unit else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(key, value, allowed)
    v = float(value)
    if not (v == v and abs(v) != float("inf")) or v < 0 or (v == 0 and not allow_zero):
        raise ModelError(key, value, allowed)
    return v


def check_finite(key: str, value: Any, unit: str = "") -> float:
    """Return ``value`` as float if it is a finite real number."""
    allowed = "a finite number" + (f" [{unit}]" if unit else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(key, value, allowed)
    v = float(value)
    if not (v == v and abs(v) != float("inf")):
        raise ModelError(key, value, allowed)
    return v


PLAUSIBLE: dict[str, tuple[float, float]] = {
    "kg": (1e-3, 1e7), "kg m^2": (1e-3, 1e9), "N": (1.0, 1e8), "N/m": (1.0, 1e13),
    "N s/m": (1e-3, 1e10), "m": (1e-3, 1e4), "N m^2": (1.0, 1e13), "N/m^2": (1.0, 1e13),
    "N s/m^2": (1e-3, 1e10), "Pa": (1e3, 1e13), "kg/m": (1e-3, 1e6), "kg/m^3": (1.0, 1e5),
    "m^2": (1e-8, 10.0), "m^4": (1e-12, 1e3),
}
"""Plausible magnitude ``(lo, hi)`` of a vehicle or track parameter by unit: a railway
vehicle or track lies well inside; beyond, a value is a typo or a unit slip and the
matrices overflow or turn singular (docs/campaign.md, "Ranges")."""


def check_plausible(key: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
    """``value`` if its magnitude lies in :data:`PLAUSIBLE` ``[unit]`` (0 allowed with
    ``allow_zero``; a unit not in the table is not checked), else :class:`ModelError`."""
    if unit not in PLAUSIBLE or (allow_zero and value == 0.0):
        return value
    lo, hi = PLAUSIBLE[unit]
    if not lo <= abs(value) <= hi:
        zero = "0 or " if allow_zero else ""
        raise ModelError(key, value, f"{zero}a magnitude in [{lo:g}, {hi:g}] [{unit}]")
    return value
