"""Spectral fatigue: Miner damage of a stationary Gaussian response from its PSD's moments.

A response (a contact force, a pad force, a moment) with the one-sided PSD ``G(Omega)`` in
route frequency ``Omega`` [rad/m] has the moments ``m_k = int Omega^k G dOmega``
(:func:`moments`), so its rates are per metre travelled: ``nu0 = sqrt(m2/m0) / 2 pi``
up-crossings of the mean and ``nu_p = sqrt(m4/m2) / 2 pi`` peaks per metre. Over a distance
``L`` [m], with the one-slope S-N curve ``N(S) = n_ref (S / s_ref)^-m`` of the range ``S``
(Miner: damage ``sum (S_i / s_ref)^m / n_ref``):

* **narrow band** (Rayleigh amplitudes, one cycle per up-crossing):
  ``D = nu0 L (2 sqrt(2 m0))^m Gamma(1 + m/2) / (n_ref s_ref^m)``;
* **Dirlik** (1985; the rainflow-range density of a broadband process fitted to
  simulations, as summarised by Bishop & Sherratt 1989): with ``x_m = (m1/m0)
  sqrt(m2/m4)``, ``gamma = m2 / sqrt(m0 m4)``, ``D1 = 2 (x_m - gamma^2) / (1 + gamma^2)``,
  ``R = (gamma - x_m - D1^2) / (1 - gamma - D1 + D1^2)``, ``D2 = (1 - gamma - D1 + D1^2) /
  (1 - R)``, ``D3 = 1 - D1 - D2``, ``Q = 1.25 (gamma - D3 - D2 R) / D1`` and ``Z = S / (2
  sqrt m0)``, the range density is ``[D1/Q e^{-Z/Q} + D2 Z/R^2 e^{-Z^2/2R^2} + D3 Z
  e^{-Z^2/2}] / (2 sqrt m0)``, at ``nu_p`` cycles per metre; so ``E[S^m] = (2 sqrt m0)^m
  [D1 Q^m Gamma(1 + m) + sqrt(2)^m Gamma(1 + m/2) (D2 |R|^m + D3)]``.

Narrow band bounds a Gaussian process's rainflow damage from above; Dirlik is within a few
per cent of it for the usual spectra (``tests/analysis/test_spectral_fatigue.py`` measures
both against the ``rainflow`` package, ASTM E1049, on simulated processes). Only one S-N
slope is offered here; a knee (two slopes) is left out for now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_rail.errors import ModelError


@dataclass(frozen=True)
class SNCurve:
    """A one-slope S-N curve ``N(S) = n_ref (S / s_ref)^-m`` of the stress or force range S.

    Attributes
    ----------
    m: the slope [-] (3 to 5 for welded steel and rails, 8-12 for concrete).
    s_ref: the reference range [the response's unit, e.g. N].
    n_ref: the cycles to failure at ``s_ref`` [-].
    """

    m: float
    s_ref: float
    n_ref: float

    def __post_init__(self) -> None:
        for key, value in (("m", self.m), ("s_ref", self.s_ref), ("n_ref", self.n_ref)):
            if isinstance(value, bool) or not math.isfinite(value) or value <= 0:
                raise ModelError(f"S-N curve {key}", value, "a finite number > 0")


def moments(omega: np.ndarray, psd: np.ndarray, orders: tuple[int, ...] = (0, 1, 2, 4)
            ) -> np.ndarray:
    """``m_k = int Omega^k G(Omega) dOmega`` for ``orders`` by the trapezoidal rule over the
    grid ``omega`` [rad/m] (n,), ascending, of the one-sided PSD ``psd`` (n,) [unit²/(rad/m)]:
    an array of len(orders) [unit² (rad/m)^k]."""
    from scipy.integrate import trapezoid

    om = np.asarray(omega, dtype=float)
    g = np.asarray(psd, dtype=float)
    return np.array([float(trapezoid(om ** k * g, om)) for k in orders])


def narrow_band_damage(m0: float, m2: float, curve: SNCurve, distance: float) -> float:
    """Miner damage [-] over ``distance`` [m] of a narrow-band Gaussian response with the
    moments ``m0`` [unit²], ``m2`` [unit² (rad/m)²] (module docstring)."""
    nu0 = math.sqrt(m2 / m0) / (2.0 * math.pi)
    mean_sm = (2.0 * math.sqrt(2.0 * m0)) ** curve.m * math.gamma(1.0 + curve.m / 2.0)
    return nu0 * distance * mean_sm / (curve.n_ref * curve.s_ref ** curve.m)


def dirlik_damage(m0: float, m1: float, m2: float, m4: float, curve: SNCurve,
                  distance: float) -> float:
    """Dirlik's Miner damage [-] over ``distance`` [m] of a Gaussian response with the
    moments ``m0, m1, m2, m4`` (module docstring)."""
    xm = (m1 / m0) * math.sqrt(m2 / m4)
    gamma = m2 / math.sqrt(m0 * m4)
    d1 = 2.0 * (xm - gamma ** 2) / (1.0 + gamma ** 2)
    r = (gamma - xm - d1 ** 2) / (1.0 - gamma - d1 + d1 ** 2)
    d2 = (1.0 - gamma - d1 + d1 ** 2) / (1.0 - r)
    d3 = 1.0 - d1 - d2
    q = 1.25 * (gamma - d3 - d2 * r) / d1
    m = curve.m
    mean_sm = (2.0 * math.sqrt(m0)) ** m * (
        d1 * q ** m * math.gamma(1.0 + m)
        + math.sqrt(2.0) ** m * math.gamma(1.0 + m / 2.0) * (d2 * abs(r) ** m + d3))
    nu_p = math.sqrt(m4 / m2) / (2.0 * math.pi)
    return nu_p * distance * mean_sm / (curve.n_ref * curve.s_ref ** m)
