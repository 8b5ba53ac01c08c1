"""Explicit time integrators, their stability limits and the time-step choice (SPEC §7, §10).

Both integrators advance the second-order system ``M q'' + C q' + K q = f + B P(q, t)`` of the
vehicle and the co-moving track DOFs, with the Hertz contact forces ``P`` [N] evaluated from
the displacements only (no contact damping). The kernels (:mod:`taichi_rail.kernels`) and the
numpy reference (:mod:`taichi_rail.reference`) implement the same update formulas.

Stability. The step is bounded by ``omega_max * dt <= limit``, with ``omega_max`` [rad/s] the
highest undamped natural frequency of the system linearised about the static load (Hertz
springs ``k_H`` included) from the generalised eigenproblem ``K phi = omega² M phi``:

* classical RK4: ``limit = 2.785``, the negative-real-axis end of its stability region; the
  imaginary-axis end is ``2 sqrt 2 = 2.828``, so 2.785 bounds both;
* Zhai (1996) with ``psi = phi = 1/2``: ``limit = 2.0`` for an undamped mode. For
  ``x'' = -omega² x`` and ``h = omega dt`` the one-step matrix on ``(x, v dt, a_- dt²)`` has
  the characteristic polynomial ``-lambda (lambda² - (2 - h²) lambda + 1)``: the two roots
  have product 1 and stay on the unit circle (no numerical damping) while ``|2 - h²| <= 2``,
  i.e. ``h <= 2`` — the central-difference limit. Damping lowers it (measured with
  :func:`amplification_matrix` in the tests): 1.81 at a damping ratio of 0.05, 1.35 at 0.2,
  0.83 at 0.5.

For a non-symmetric (convected) track ``omega_max`` is the largest eigenvalue modulus of the
damped state matrix (:func:`max_frequency`). Its top modes are nearly undamped (on the
imaginary axis), where RK4's edge is 2.83; over the whole left half plane RK4's stability
region contains the half disc of radius 2.6156 (reached at 122°), so ``safety * 2.785`` with
the default safety is well inside it in every direction.

:data:`DEFAULT_SAFETY` = 0.5 leaves room for the Hertz stiffening (``k_H ∝ P^{1/3}``: under
twice the static load ``omega`` grows by at most ``2^{1/6} = 1.12``) and for Zhai's loss of
range with the damping of the track modes (damping ratio up to about 0.35 stays stable at
``omega dt = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .errors import ModelError
from .system import LinearSystem

DEFAULT_SAFETY = 0.5
"""Fraction of the stability bound used by ``dt = "auto"`` (see the module docstring)."""


@dataclass(frozen=True)
class Integrator:
    """An explicit integrator.

    Attributes
    ----------
    name: campaign name (``run.integrator``).
    limit: stability limit on ``omega_max * dt`` [-] for an undamped linear mode.
    order: global order of accuracy.
    evaluations: force (contact) evaluations per step.
    """

    name: str
    limit: float
    order: int
    evaluations: int

    def __post_init__(self) -> None:
        if not self.limit > 0:
            raise ValueError(f"integrator {self.name}: limit must be > 0, got {self.limit}")


@dataclass(frozen=True)
class RK4(Integrator):
    """Classical fourth-order Runge-Kutta on the first-order form ``(q, q')``."""

    name: str = "rk4"
    limit: float = 2.785
    order: int = 4
    evaluations: int = 4


@dataclass(frozen=True)
class Zhai(Integrator):
    """Zhai's explicit two-step method (Zhai 1996, SPEC §10).

    ``q+ = q + q' dt + (1/2 + psi) q'' dt² - psi q''_- dt²``,
    ``q'+ = q' + (1 + phi) q'' dt - phi q''_- dt``, with ``q''`` the acceleration at the start
    of the step and ``q''_-`` that of the previous step. On the first step ``psi = phi = 0``,
    which equals the general formula with ``q''_- = q''``: that is how it is implemented.

    Attributes
    ----------
    psi, phi: the method's parameters [-] (1/2 each: second order).
    """

    name: str = "zhai"
    limit: float = 2.0
    order: int = 2
    evaluations: int = 1
    psi: float = 0.5
    phi: float = 0.5


INTEGRATORS: dict[str, Integrator] = {"rk4": RK4(), "zhai": Zhai()}
"""The integrators by campaign name."""


def get_integrator(name: str | Integrator) -> Integrator:
    """The integrator called ``name`` (``"rk4"`` or ``"zhai"``), or ``name`` itself."""
    if isinstance(name, Integrator):
        return name
    if name not in INTEGRATORS:
        raise ModelError("run.integrator", name, f"one of {sorted(INTEGRATORS)}")
    return INTEGRATORS[name]


def linearised_matrices(lin: LinearSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M, C, K`` (n, n) of vehicle plus co-moving track with the Hertz springs ``k_H``."""
    if lin.track is None:
        raise ModelError("track.model", "no co-moving matrices",
                         "a track with co-moving DOFs (rigid, discrete-masses, beam-fd) for the "
                         "time-domain kernels")
    M, C, K, _, _ = lin.monolithic()
    return M, C, K


def _is_symmetric(A: np.ndarray) -> bool:
    return bool(np.allclose(A, A.T, rtol=0.0, atol=1e-12 * max(np.max(np.abs(A)), 1e-300)))


def max_frequency(lin: LinearSystem) -> float:
    """Highest natural frequency ``omega_max`` [rad/s] of the linearised system.

    Symmetric ``M, C, K`` (vehicle, rigid and discrete-mass tracks): the highest undamped
    frequency from ``K phi = omega² M phi``. A track in convected coordinates (``beam-fd``)
    has a non-symmetric ``K`` (the ``-c gamma d/dx`` term) and a skew gyroscopic part of
    ``C`` (``-2 c mu d/dx``), so its frequencies are not those of ``(K, M)``: then
    ``omega_max = max |lambda|`` over the eigenvalues of the first-order state matrix
    ``[[0, I], [-M^-1 K, -M^-1 C]]`` (damped, gyroscopic, exact: an explicit step is stable
    when every ``lambda dt`` lies in the method's stability region). For the default beam
    (h = 0.1 m) this is the shortest FD wave, ``~ sqrt(16 EI / (mu h^4))`` = 7.78e4 rad/s
    (12.4 kHz) with a damping ratio of 0.0065; the bogie's Hertz modes are far below.
    """
    M, C, K = linearised_matrices(lin)
    if _is_symmetric(K) and _is_symmetric(C):
        w2 = scipy.linalg.eigh(K, M, eigvals_only=True)
        return float(np.sqrt(max(w2.max(), 0.0)))
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def stable_dt_for(omega_max: float, integrator: str | Integrator,
                  safety: float = DEFAULT_SAFETY) -> float:
    """``dt = safety * limit / omega_max`` [s] for a known ``omega_max`` [rad/s]."""
    if not 0 < safety <= 1:
        raise ValueError(f"safety = {safety!r} is not allowed: expected 0 < safety <= 1")
    return safety * get_integrator(integrator).limit / omega_max


def check_dt_for(dt: float, omega_max: float, integrator: str | Integrator) -> float:
    """Return ``dt`` [s] if ``omega_max dt`` is within the integrator's stability limit.

    Raises
    ------
    ModelError
        With key ``"run.dt"``, naming the bound, ``omega_max`` and the integrator.
    """
    integ = get_integrator(integrator)
    bound = integ.limit / omega_max
    if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and 0 < dt <= bound):
        raise ModelError("run.dt", dt,
                         f"a time step 0 < dt <= {bound:.4g} s, the stability bound of "
                         f"{integ.name} (omega_max dt <= {integ.limit}, omega_max = "
                         f"{omega_max:.6g} rad/s of the linearised system); dt = 'auto' "
                         f"picks {DEFAULT_SAFETY} of it")
    return float(dt)


def stable_dt(lin: LinearSystem, integrator: str | Integrator,
              safety: float = DEFAULT_SAFETY) -> float:
    """``dt = safety * limit / omega_max`` [s] (see the module docstring for the factor)."""
    return stable_dt_for(max_frequency(lin), integrator, safety)


def check_dt(dt: float, lin: LinearSystem, integrator: str | Integrator) -> float:
    """:func:`check_dt_for` with ``omega_max`` of the linearised system ``lin``."""
    return check_dt_for(dt, max_frequency(lin), integrator)


def amplification_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray,
                         integrator: str | Integrator, dt: float) -> np.ndarray:
    """One-step matrix of ``integrator`` on ``M q'' + C q' + K q = 0``.

    The state is ``(q, q')`` for RK4 (2n) and ``(q, q', q''_-)`` for Zhai (3n).
    """
    integ = get_integrator(integrator)
    n = M.shape[0]
    Ak = np.linalg.solve(M, K)
    Ac = np.linalg.solve(M, C)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Ak, -Ac]])
    if integ.name == "rk4":
        Z = A * dt
        eye = np.eye(2 * n)
        return eye + Z @ (eye + Z / 2 @ (eye + Z / 3 @ (eye + Z / 4)))
    psi, phi = integ.psi, integ.phi
    acc = np.hstack([-Ak, -Ac, np.zeros((n, n))])  # q'' from the state
    I0 = np.hstack([np.eye(n), np.zeros((n, 2 * n))])
    I1 = np.hstack([np.zeros((n, n)), np.eye(n), np.zeros((n, n))])
    I2 = np.hstack([np.zeros((n, 2 * n)), np.eye(n)])
    q_new = I0 + dt * I1 + (0.5 + psi) * dt**2 * acc - psi * dt**2 * I2
    v_new = I1 + (1 + phi) * dt * acc - phi * dt * I2
    return np.vstack([q_new, v_new, acc])


def spectral_radius(lin: LinearSystem, integrator: str | Integrator, dt: float) -> float:
    """Spectral radius of the one-step matrix for the linearised damped system at ``dt`` [s];
    ``<= 1`` means the step is stable for it."""
    M, C, K = linearised_matrices(lin)
    G = amplification_matrix(M, C, K, integrator, dt)
    return float(np.max(np.abs(np.linalg.eigvals(G))))
