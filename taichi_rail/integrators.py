"""Time integrators (explicit RK4 and Zhai, implicit Newmark), their stability limits and the
time-step choice of the explicit ones.

Each integrator advances the second-order system ``M q'' + C q' + K q = f + B P(q, t)`` of the
vehicle and the track DOFs (co-moving or on a fixed mesh), with the Hertz contact forces
``P`` [N] evaluated from the displacements only (no contact damping). Each integrator is one
class that owns its stage formulas: :meth:`Integrator.numpy_step` (the numpy reference,
:mod:`taichi_rail.reference`), :meth:`Integrator.taichi_step` (the Taichi code the kernel
builder splices into the ensemble kernel, :mod:`taichi_rail.kernels.builder`) and
:meth:`Integrator.one_step_matrix` (:func:`amplification_matrix`, the stability checks); the
two steps use the same update formulas in the same floating-point order. A new integrator is
a new subclass registered in :data:`INTEGRATORS`: nothing else dispatches on its name.

An implicit integrator (:attr:`Integrator.implicit`) also gives the coefficients ``(c_v,
c_d)`` of its effective matrix ``M + c_v C + c_d K`` (:meth:`Integrator.operator_coefficients`):
:mod:`taichi_rail.implicit` factorises the case's operators from them alone, and ``c_d``
scales the dynamic flexibility through which its step solves the contact forces. Newmark's
step (:class:`Newmark`) gives its pieces to the others: the Newton solve (:meth:`Newmark.newton`,
:meth:`Newmark.taichi_newton`) and the right-hand side's functions; HHT-α
(:mod:`taichi_rail.hht`) is such a step, in its own module.

Stability. Newmark (average acceleration) is A-stable: no step bound, its step is chosen
for accuracy (:class:`Newmark`). An explicit step is stable on the linearised system (Hertz
springs ``k_H`` at the static load included) when every eigenvalue ``lambda`` of its
first-order state matrix
``[[0, I], [-M^-1 K, -M^-1 C]]`` has ``lambda dt`` inside the method's stability region.
:func:`step_bound` finds that edge for the **damped** system, mode by mode
(:meth:`Integrator.mode_limits`), and the bound used is the smaller of it and the radius rule
``omega_max * dt <= limit`` (``omega_max`` the highest undamped frequency of
``K phi = omega² M phi``, or ``max |lambda|`` for a convected track):

* classical RK4: ``limit = 2.785``, the negative-real-axis end of its stability region; the
  imaginary-axis end is ``2 sqrt 2 = 2.828``. RK4 maps each eigenvalue to ``R(lambda dt)``,
  so the modal edge is exact; in some directions it is below 2.785 (2.6156 at 122°, a
  damping ratio of 0.53), which the radius rule alone would miss.
* Zhai (1996) with ``psi = phi = 1/2``: ``limit = 2.0`` for an undamped mode. For
  ``x'' = -omega² x`` and ``h = omega dt`` the one-step matrix on ``(x, v dt, a_- dt²)`` has
  the characteristic polynomial ``-lambda (lambda² - (2 - h²) lambda + 1)``: the two roots
  have product 1 and stay on the unit circle (no numerical damping) while ``|2 - h²| <= 2``,
  i.e. ``h <= 2`` — the central-difference limit. Damping lowers it: 1.81 at a damping ratio
  of 0.05, 1.35 at 0.2, 0.83 at 0.5. On the flat wagon of the quickstart the damped edge is
  ``omega_max dt = 1.36``; the undamped rule accepted steps up to 2.0, where nonlinear runs
  diverged into loss of contact without running away. Zhai's modal edge is exact only for
  classical damping, so :func:`step_bound` checks it on the whole one-step matrix.

:data:`DEFAULT_SAFETY` = 0.5 leaves room for the Hertz stiffening (``k_H ∝ P^{1/3}``: under
twice the static load ``omega`` grows by at most ``2^{1/6} = 1.12``) and for Zhai's loss of
range with the damping of the track modes (damping ratio up to about 0.35 stays stable at
``omega dt = 1``).
"""

# No `from __future__ import annotations`: Taichi reads the annotations of the ``@ti.func``
# stage code below at run time.

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from .errors import ModelError
from .system import LinearSystem

DEFAULT_SAFETY = 0.5
"""Fraction of the stability bound used by ``dt = "auto"`` (see the module docstring)."""


@dataclass(frozen=True)
class Integrator:
    """A time integrator (explicit, or implicit where :attr:`implicit` says so).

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

    modal_bound_is_exact = True
    """Whether :meth:`mode_limits` gives the exact bound of any linear system (a method
    that is a function of the state matrix, as RK4), or only of classically damped ones
    (then :func:`step_bound` verifies it on the whole one-step matrix)."""

    def mode_limits(self, lam: np.ndarray) -> np.ndarray:
        """The largest stable ``dt |lambda|`` [-] for each eigenvalue ``lambda`` [1/s]
        (complex, ``Im >= 0``, ``Re <= 0``) of the first-order state matrix."""
        raise NotImplementedError

    work: ClassVar[tuple[str, ...]] = ()
    """Names of the per-DOF work arrays (pack layout ``(R / L, n, L)``) that
    :meth:`taichi_step` uses; the launcher allocates them (``acc``: the accelerations)."""

    implicit: ClassVar[bool] = False
    """Whether the step needs the case's constant implicit operators
    (:mod:`taichi_rail.implicit`: the kernel then has an ``implicit`` argument group and the
    right-hand side the functions :meth:`Newmark.taichi_step` names)."""

    def work_width(self, name: str, n: int, n_w: int) -> int:
        """The number of ``L``-vectors per pack of work array ``name`` for ``n`` DOFs and
        ``n_w`` wheels (default: one per DOF)."""
        return n

    def numpy_step(self, rhs: Any, s: int, dt: float, y: np.ndarray, v: np.ndarray,
                   a_prev: np.ndarray, P: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step ``s -> s + 1`` of ``dt`` [s] on (R, n) arrays (numpy reference).

        Parameters
        ----------
        rhs: the right-hand side: ``rhs.accel(y, v, P, t)`` the accelerations [m/s²]
            (R, n) under the contact forces ``P`` [N] (R, n_w) at time ``t`` [s];
            ``rhs.contact(y, t)`` the contact forces of the displacements ``y`` at ``t``.
        s: the global step index (the step starts at ``t = s dt``). dt: time step [s].
        y, v, a_prev: displacements [m], velocities [m/s] and the previous step's
            accelerations [m/s²] at the start of the step (not modified).
        P: the contact forces [N] at the start of the step (R, n_w).

        Returns
        -------
        ``(y, v, a_prev)`` at the end of the step (new arrays, or ``a_prev`` itself where
        the method keeps none).
        """
        raise NotImplementedError

    def taichi_step(self, ti: Any, pk: Any, n: int, rhs: Any) -> Any:
        """The ``@ti.func`` ``step(model, state, work, p, s, t, t_next, dt, P, xoff)`` that
        advances pack ``p`` by one step in place, spliced into the ensemble kernel by
        :func:`taichi_rail.kernels.builder.build`.

        Parameters
        ----------
        ti: the Taichi module. pk: the pack helpers of
            :func:`taichi_rail.packs.pack_functions`. n: the number of DOFs (vehicle and
            track), compile-time.
        rhs: the kernel's right-hand side, two ``@ti.func``: ``rhs.accel(model, u, ud, p, P,
            t, xoff, out)`` writes the accelerations [m/s²] of every DOF of pack ``p`` into
            ``out`` for the displacements ``u``, velocities ``ud`` and the contact forces
            ``P`` ((n_w, L) matrix [N]) at time ``t`` [s]; ``rhs.contact(model, u, t, p,
            xoff)`` returns the contact forces of ``u`` at ``t``. ``xoff`` [m] is the moving
            window's offset; ``model`` the kernel's
            :class:`~taichi_rail.kernels.builder.KernelModel` (pass it through).

        The returned function reads and writes ``state.y``, ``state.v``, ``state.a_prev``
        (pack layout) and the arrays of :attr:`work` in ``work``; ``s`` is the global step
        index, ``t = s dt`` and ``t_next = (s + 1) dt`` [s] as the kernel computes them,
        ``P`` the contact forces at the start of the step. Follow the Taichi rules of
        :mod:`taichi_rail.packs`.
        """
        raise NotImplementedError

    def one_step_matrix(self, Ak: np.ndarray, Ac: np.ndarray, dt: float) -> np.ndarray:
        """The one-step (amplification) matrix on ``q'' = -Ak q - Ac q'`` ((n, n) each:
        ``M^-1 K`` [1/s²] and ``M^-1 C`` [1/s]) at ``dt`` [s] (:func:`amplification_matrix`)."""
        raise NotImplementedError

    def operator_coefficients(self, dt: float) -> tuple[float, float]:
        """An implicit step's coefficients ``(c_v, c_d)`` ([s], [s²]) of its effective matrix
        ``M + c_v C + c_d K`` at ``dt`` [s]: :func:`taichi_rail.implicit.operators` builds the
        case's constant operators from them alone (and caches them by them), and ``c_d`` is
        the scale of the dynamic flexibility between the contact points (the track's
        ``flex`` and the vehicle's ``H_v W``, :class:`Newmark`). Explicit integrators have
        none."""
        raise NotImplementedError(f"{self.name} is explicit: it has no effective matrix")


@dataclass(frozen=True)
class RK4(Integrator):
    """Classical fourth-order Runge-Kutta on the first-order form ``(q, q')``."""

    name: str = "rk4"
    limit: float = 2.785
    order: int = 4
    evaluations: int = 4

    def mode_limits(self, lam: np.ndarray) -> np.ndarray:
        """Where the ray from 0 through ``lambda`` leaves the region ``|R(z)| <= 1``,
        ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`` (exact: RK4 maps each eigenvalue ``lambda``
        of the state matrix to ``R(lambda dt)``)."""
        u = lam / np.abs(lam)

        def growth(h: np.ndarray) -> np.ndarray:
            z = h * u
            return np.abs(1.0 + z * (1.0 + z / 2.0 * (1.0 + z / 3.0 * (1.0 + z / 4.0))))

        return first_exit(growth, lam.size, 3.0)

    work = ("ys", "vs", "acc", "sy", "sv")
    """Stage displacements and velocities, the stage accelerations and the two weighted
    sums of the stage velocities and accelerations."""

    def numpy_step(self, rhs, s, dt, y, v, a_prev, P):
        """Classical RK4 on ``(q, q')``: stages at ``t``, ``t + dt/2`` (twice) and
        ``t + dt``, weights 1, 2, 2, 1 (see :meth:`Integrator.numpy_step`)."""
        t = s * dt
        t_next = (s + 1) * dt
        a1 = rhs.accel(y, v, P, t)
        h = 0.5 * dt
        y2, v2 = y + h * v, v + h * a1
        a2 = rhs.accel(y2, v2, rhs.contact(y2, t + h), t + h)
        y3, v3 = y + h * v2, v + h * a2
        a3 = rhs.accel(y3, v3, rhs.contact(y3, t + h), t + h)
        y4, v4 = y + dt * v3, v + dt * a3
        a4 = rhs.accel(y4, v4, rhs.contact(y4, t_next), t_next)
        y = y + (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return y, v, a_prev

    def taichi_step(self, ti, pk, n, rhs):
        """RK4 on every DOF of a pack (see :meth:`Integrator.taichi_step`): the stage
        bookkeeping is one run-time loop over the DOFs (not unrolled vehicle code, which
        keeps the compile time down); the stage sums ``sy``, ``sv`` hold ``v1 + 2 v2 + 2 v3``
        and ``a1 + 2 a2 + 2 a3``, summed in the order of :meth:`numpy_step` (the two agree
        to round-off: the kernel is compiled with fast-math)."""
        ld, put = pk.ld, pk.put
        accel, contact = rhs.accel, rhs.contact

        @ti.func
        def stage(y: ti.template(), v: ti.template(), ys: ti.template(), vs: ti.template(),
                  acc: ti.template(), sy: ti.template(), sv: ti.template(), p,
                  weight: ti.template(), first: ti.template(), h):
            # add this stage's (velocity, acceleration) with ``weight`` to the sums (start
            # them on the first stage), then the next stage's state (y + h vs, v + h acc)
            # into (ys, vs)
            for i in range(n):
                vi = ld(vs, p, i)
                ai = ld(acc, p, i)
                if ti.static(first):
                    vi = ld(v, p, i)
                    put(sy, p, i, vi)
                    put(sv, p, i, ai)
                else:
                    put(sy, p, i, ld(sy, p, i) + weight * vi)
                    put(sv, p, i, ld(sv, p, i) + weight * ai)
                put(vs, p, i, ld(v, p, i) + h * ai)
                put(ys, p, i, ld(y, p, i) + h * vi)

        @ti.func
        def rk4(model: ti.template(), y: ti.template(), v: ti.template(), ys: ti.template(),
                vs: ti.template(), acc: ti.template(), sy: ti.template(), sv: ti.template(), p,
                t, t_next, dt, P, xoff):
            accel(model, y, v, p, P, t, xoff, acc)
            h = 0.5 * dt
            stage(y, v, ys, vs, acc, sy, sv, p, 1.0, True, h)
            P2 = contact(model, ys, t + h, p, xoff)
            accel(model, ys, vs, p, P2, t + h, xoff, acc)
            stage(y, v, ys, vs, acc, sy, sv, p, 2.0, False, h)
            P3 = contact(model, ys, t + h, p, xoff)
            accel(model, ys, vs, p, P3, t + h, xoff, acc)
            stage(y, v, ys, vs, acc, sy, sv, p, 2.0, False, dt)
            P4 = contact(model, ys, t_next, p, xoff)
            accel(model, ys, vs, p, P4, t_next, xoff, acc)
            for i in range(n):
                put(y, p, i, ld(y, p, i) + (dt / 6.0) * (ld(sy, p, i) + ld(vs, p, i)))
                put(v, p, i, ld(v, p, i) + (dt / 6.0) * (ld(sv, p, i) + ld(acc, p, i)))

        @ti.func
        def step(model: ti.template(), state: ti.template(), work: ti.template(), p, s, t,
                 t_next, dt, P, xoff):
            rk4(model, state.y, state.v, work.ys, work.vs, work.acc, work.sy, work.sv, p, t,
                t_next, dt, P, xoff)

        return step

    def one_step_matrix(self, Ak, Ac, dt):
        """``R(A dt)``, ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24``, on ``(q, q')`` (2n)."""
        n = Ak.shape[0]
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Ak, -Ac]])
        Z = A * dt
        eye = np.eye(2 * n)
        return eye + Z @ (eye + Z / 2 @ (eye + Z / 3 @ (eye + Z / 4)))


@dataclass(frozen=True)
class Zhai(Integrator):
    """Zhai's explicit two-step method (Zhai 1996).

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

    modal_bound_is_exact = False

    def mode_limits(self, lam: np.ndarray) -> np.ndarray:
        """Each complex pair as the oscillator ``x'' + 2 zeta omega x' + omega² x = 0`` with
        ``omega = |lambda|``, ``zeta = -Re lambda / |lambda|`` (exact for classical damping);
        a real eigenvalue as the smaller of the critically damped oscillator's edge and 1,
        the edge of Zhai's velocity update (two-step Adams-Bashforth) on ``v' = lambda v``."""
        zeta = np.clip(-lam.real / np.abs(lam), 0.0, 1.0)
        real = lam.imag <= 1e-12 * np.abs(lam)
        zeta = np.where(real, 1.0, zeta)
        edges = first_exit(lambda h: self._oscillator_radius(h, zeta), lam.size, 2.05)
        return np.where(real, np.minimum(edges, 1.0), edges)

    def _oscillator_radius(self, h: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Spectral radius of the one-step matrix on ``(x, v dt, a_- dt²)`` of the
        oscillator at ``h = omega dt``, (N,) for (N,) ``h`` and ``zeta``."""
        psi, phi = self.psi, self.phi
        acc = np.stack([-h * h, -2.0 * zeta * h, np.zeros_like(h)], axis=-1)  # a dt²
        G = np.empty(h.shape + (3, 3))
        G[..., 0, :] = np.array([1.0, 1.0, -psi]) + (0.5 + psi) * acc
        G[..., 1, :] = np.array([0.0, 1.0, -phi]) + (1.0 + phi) * acc
        G[..., 2, :] = acc
        return np.max(np.abs(np.linalg.eigvals(G)), axis=-1)

    work = ("acc",)
    """The accelerations at the start of the step."""

    def numpy_step(self, rhs, s, dt, y, v, a_prev, P):
        """Zhai's update (class docstring; see :meth:`Integrator.numpy_step`)."""
        t = s * dt
        a1 = rhs.accel(y, v, P, t)
        ap = a1 if s == 0 else a_prev
        psi, phi = self.psi, self.phi
        y = y + dt * v + ((0.5 + psi) * dt * dt) * a1 - (psi * dt * dt) * ap
        v = v + ((1.0 + phi) * dt) * a1 - (phi * dt) * ap
        return y, v, a1

    def taichi_step(self, ti, pk, n, rhs):
        """Zhai's update on every DOF of a pack (see :meth:`Integrator.taichi_step`);
        ``psi``, ``phi`` are compile-time."""
        ld, put = pk.ld, pk.put
        accel = rhs.accel
        psi, phi = self.psi, self.phi

        @ti.func
        def zhai(model: ti.template(), y: ti.template(), v: ti.template(), ap: ti.template(),
                 acc: ti.template(), p, s, t, dt, P, xoff):
            accel(model, y, v, p, P, t, xoff, acc)
            for i in range(n):
                ai = ld(acc, p, i)
                if s == 0:
                    put(ap, p, i, ai)
                api = ld(ap, p, i)
                put(y, p, i, ld(y, p, i) + dt * ld(v, p, i)
                    + ((0.5 + psi) * dt * dt) * ai - (psi * dt * dt) * api)
                put(v, p, i, ld(v, p, i) + ((1.0 + phi) * dt) * ai - (phi * dt) * api)
                put(ap, p, i, ai)

        @ti.func
        def step(model: ti.template(), state: ti.template(), work: ti.template(), p, s, t,
                 t_next, dt, P, xoff):
            zhai(model, state.y, state.v, state.a_prev, work.acc, p, s, t, dt, P, xoff)

        return step

    def one_step_matrix(self, Ak, Ac, dt):
        """The matrix on ``(q, q', q''_-)`` (3n)."""
        n = Ak.shape[0]
        psi, phi = self.psi, self.phi
        acc = np.hstack([-Ak, -Ac, np.zeros((n, n))])  # q'' from the state
        I0 = np.hstack([np.eye(n), np.zeros((n, 2 * n))])
        I1 = np.hstack([np.zeros((n, n)), np.eye(n), np.zeros((n, n))])
        I2 = np.hstack([np.zeros((n, 2 * n)), np.eye(n)])
        q_new = I0 + dt * I1 + (0.5 + psi) * dt**2 * acc - psi * dt**2 * I2
        v_new = I1 + (1 + phi) * dt * acc - phi * dt * I2
        return np.vstack([q_new, v_new, acc])


NOT_CONVERGED_FORCE = 1.0e30
"""The contact force [N] Newmark's step gives a realisation whose Newton did not converge:
far beyond the runner's runaway limit, so the realisation is flagged unstable."""


@dataclass(frozen=True)
class Newmark(Integrator):
    """Newmark's implicit method (average acceleration: ``beta = 1/4``, ``gamma = 1/2``),
    the linear model in the effective matrix and the Hertz contact forces solved exactly at
    every step by Newton through the dynamic flexibility at the contact points.

    ``y+ = y + dt v + dt² ((1/2 - beta) a + beta a+)``, ``v+ = v + dt ((1 - gamma) a +
    gamma a+)``, with ``a+`` from ``M a+ + C v+ + K y+ = f(t+) + B P+`` (``M, C, K`` the
    vehicle's and the track's linear matrices, support elements at their nominal values;
    what differs from them, as a hung sleeper or a lifted pad, is in ``f``, evaluated at the
    predictor: :mod:`taichi_rail.implicit`). With ``y*, v*`` the predictor (``a+ = 0``) and
    ``A_eff^-1`` the inverse of ``I + gamma dt M^-1 C + beta dt² M^-1 K``:

    1. ``a0 = A_eff^-1 accel(y*, v*, P = 0, t+)``, the trial state ``y* + beta dt² a0`` and
       its compressions ``delta0`` (irregularity and wheel flats at ``t+``);
    2. ``delta(P) = delta0 - F P``, ``F = beta dt² G A_eff^-1 M^-1 Gᵀ`` (n_w, n_w) the
       flexibility between the contact points (vehicle and track; on a fixed mesh where the
       wheels are at ``t+``); Newton on ``P - law(delta(P)) = 0`` from the previous step's
       forces, per realisation until every ``|dP_j| <= tolerance * P_s,j`` (then that
       realisation is left alone, so a realisation's result does not depend on the others of
       its pack); the linearised law converges in one step, loss of contact gives ``P = 0``
       exactly;
    3. ``a+ = a0 + A_eff^-1 M^-1 B P``, then ``y+``, ``v+``.

    Linear stability: the average-acceleration method is the trapezoidal rule, A-stable (no
    step bound: :meth:`mode_limits` is infinite), second order, with no numerical damping;
    the step is chosen for accuracy (:func:`ensembles.step_rule.accuracy_dt`).

    Attributes
    ----------
    beta, gamma: Newmark's parameters [-].
    tolerance: Newton's tolerance on the force increment relative to the static load [-].
    max_iterations: Newton iterations at most per step; a realisation not converged then
        gets the contact forces :data:`NOT_CONVERGED_FORCE`, which the runner's runaway
        check flags unstable (never averaged in).
    """

    name: str = "newmark"
    limit: float = math.inf
    order: int = 2
    evaluations: int = 1
    beta: float = 0.25
    gamma: float = 0.5
    tolerance: float = 1e-10
    max_iterations: int = 30

    implicit = True

    def mode_limits(self, lam: np.ndarray) -> np.ndarray:
        """Unconditionally stable: infinite for every mode."""
        return np.full(lam.shape, np.inf)

    def operator_factors(self) -> tuple[float, float]:
        """``(k_v, k_d)`` [-] with ``c_v = k_v dt``, ``c_d = k_d dt²``
        (:meth:`operator_coefficients`): ``(gamma, beta)``. Plain numbers, so that the
        kernel forms ``c_v``, ``c_d`` from its run-time ``dt`` with the same operations as
        the host."""
        return self.gamma, self.beta

    def operator_coefficients(self, dt: float) -> tuple[float, float]:
        """``(c_v, c_d) = (gamma dt, beta dt²)`` ([s], [s²]): the effective matrix
        ``M + gamma dt C + beta dt² K`` (see :meth:`Integrator.operator_coefficients`)."""
        k_v, k_d = self.operator_factors()
        return k_v * dt, k_d * dt * dt

    work = ("ys", "vs", "acc", "newton")
    """The predictor displacements and velocities, ``a0`` (the step's accelerations without
    contact forces) and Newton's arrays (:data:`NEWTON_LAYOUT`)."""

    def work_width(self, name: str, n: int, n_w: int) -> int:
        """``newton``: ``2 n_w² + 3 n_w`` (flexibility, Jacobian, ``delta0``, the increment
        and the forces); the others one per DOF."""
        return 2 * n_w * n_w + 3 * n_w if name == "newton" else n

    def numpy_step(self, rhs, s, dt, y, v, a_prev, P):
        """Newmark's step (class docstring) on (R, n) arrays; ``rhs`` has, besides ``accel``
        and ``contact``, ``ops`` (the :class:`~taichi_rail.implicit.ImplicitOperators`),
        ``compression(y, t)`` (R, n_w) [m], ``law(delta)`` / ``slope(delta)`` [N, N/m],
        ``gradient(t)`` ``d delta / d y`` (n_w, n), ``loads(t)`` the accelerations per
        newton of each contact force (n, n_w), ``static`` (n_w,) [N] and ``prescribed``;
        optionally ``local(t)`` (n_w,) [m/N], compliances in series with the contact law,
        added to the diagonal of ``F`` (the law then acts on ``d0 - (F + G) P``)."""
        t, t_next = s * dt, (s + 1) * dt
        a = rhs.accel(y, v, P, t) if s == 0 else a_prev
        ops = rhs.ops
        ys = y + dt * v + ((0.5 - self.beta) * dt * dt) * a
        vs = v + ((1.0 - self.gamma) * dt) * a
        E = ops.effective
        a0 = rhs.accel(ys, vs, np.zeros_like(P), t_next) @ E.T
        Z = E @ rhs.loads(t_next)
        if rhs.prescribed:
            Pn = np.broadcast_to(rhs.static, P.shape).copy()
        else:
            d0 = rhs.compression(ys + ops.c_d * a0, t_next)
            F = -ops.c_d * (rhs.gradient(t_next) @ Z)
            local = getattr(rhs, "local", None)
            if local is not None:  # an interior flexibility in series: F + diag(g)
                F = F + np.diag(local(t_next))
            Pn = self.newton(d0, F, P, rhs.law, rhs.slope, rhs.static)
        an = a0 + Pn @ Z.T
        return ys + ops.c_d * an, vs + ops.c_v * an, an

    def newton(self, d0: np.ndarray, F: np.ndarray, P: np.ndarray, law: Callable,
               slope: Callable, scale: np.ndarray) -> np.ndarray:
        """The contact forces (R, n_w) [N] with ``P = law(d0 - F P)`` from the start ``P``
        (numpy twin of the kernel's Newton: the same stopping rule per realisation)."""
        P = P.copy()
        active = np.ones(P.shape[0], dtype=bool)
        eye = np.eye(F.shape[0])
        for _ in range(self.max_iterations):
            d = d0 - P @ F.T
            g = P - law(d)
            J = eye + slope(d)[:, :, None] * F[None]
            step = np.linalg.solve(J, g[..., None])[..., 0]
            P = np.where(active[:, None], P - step, P)
            active &= ~np.all(np.abs(step) <= self.tolerance * scale, axis=1)
            if not active.any():
                break
        return np.where(active[:, None], NOT_CONVERGED_FORCE, P)

    def newton_layout(self, nw: int) -> tuple[int, int, int]:
        """Where ``delta0``, the residual (then the increment) and the forces start in the
        ``newton`` work array of ``nw`` wheels; the flexibility ``F`` (row-major) is at 0,
        the Jacobian at ``nw²``."""
        D0 = 2 * nw * nw
        return D0, D0 + nw, D0 + 2 * nw

    def taichi_newton(self, ti, pk, rhs):
        """The ``@ti.func`` ``solve_newton(model, w, p)``: Newton on ``P - law(delta0 - F P)
        = 0`` (class docstring) per realisation of pack ``p``, on the ``newton`` work array
        ``w`` (:meth:`newton_layout`: ``F`` and ``delta0`` given, the forces from their start
        value to the solution, :data:`NOT_CONVERGED_FORCE` where it did not converge)."""
        ld, put, splat = pk.ld, pk.put, pk.splat
        nw = rhs.n_w
        tol, iterations = self.tolerance, self.max_iterations
        F0, J0 = 0, nw * nw  # the flexibility, the Jacobian (row-major)
        D0, X0, P0 = self.newton_layout(nw)  # delta0; the residual, then the increment; P

        @ti.func
        def vabs(x):
            return ti.max(x, 0.0 - x)

        @ti.func
        def solve_newton(model: ti.template(), w: ti.template(), p):
            # Newton on P - law(delta0 - F P) = 0 (class docstring), per realisation
            active = splat(1.0)
            for _ in range(iterations):
                for j in range(nw):
                    d = ld(w, p, D0 + j)
                    for k in range(nw):
                        d = d - ld(w, p, F0 + j * nw + k) * ld(w, p, P0 + k)
                    force, slope = rhs.law(model, d, j)
                    put(w, p, X0 + j, ld(w, p, P0 + j) - force)
                    for k in range(nw):
                        put(w, p, J0 + j * nw + k,
                            slope * ld(w, p, F0 + j * nw + k) + ti.select(j == k, 1.0, 0.0))
                # Gaussian elimination without pivoting: J = I + D F, D >= 0 diagonal and F
                # positive definite, so every leading minor is positive
                for c in range(nw):
                    inv = 1.0 / ld(w, p, J0 + c * nw + c)
                    for r in range(c + 1, nw):
                        m = ld(w, p, J0 + r * nw + c) * inv
                        for k in range(c + 1, nw):
                            put(w, p, J0 + r * nw + k,
                                ld(w, p, J0 + r * nw + k) - m * ld(w, p, J0 + c * nw + k))
                        put(w, p, X0 + r, ld(w, p, X0 + r) - m * ld(w, p, X0 + c))
                for cc in range(nw):
                    c = nw - 1 - cc
                    x = ld(w, p, X0 + c)
                    for k in range(c + 1, nw):
                        x = x - ld(w, p, J0 + c * nw + k) * ld(w, p, X0 + k)
                    put(w, p, X0 + c, x / ld(w, p, J0 + c * nw + c))
                converged = splat(1.0)
                for j in range(nw):
                    x = ld(w, p, X0 + j)
                    put(w, p, P0 + j, ld(w, p, P0 + j) - active * x)
                    small = vabs(x) <= tol * model.wheels.static_load[j]
                    converged = ti.select(small, converged, 0.0)
                active = ti.select(converged > 0.0, 0.0, active)
                if active.sum() == 0.0:
                    break
            for j in range(nw):  # not converged: a force the runner flags (never used)
                put(w, p, P0 + j, ti.select(active > 0.0, NOT_CONVERGED_FORCE,
                                            ld(w, p, P0 + j)))

        return solve_newton

    def taichi_contact(self, ti, pk, n, rhs):
        """``contact_forces(model, y, ys, acc, w, p, t_next, xoff, P, trial, c_d, a)``: the
        contact forces at ``t_next`` and the accelerations they add, shared by the implicit
        steps (:meth:`taichi_step`, :mod:`taichi_rail.hht`). The trial state ``y = ys +
        trial acc`` (``trial`` [s²]) gives the compressions; Newton (:meth:`taichi_newton`)
        solves the forces through the flexibility scaled by ``c_d`` [s²], from the forces
        ``P`` [N] of the step's start, into ``w``; then ``a = A_eff^-1 M^-1 B P+`` (``rhs``
        as :meth:`taichi_step`). Moving forces keep their static loads."""
        ld, put, splat = pk.ld, pk.put, pk.splat
        row = pk.row
        nw, prescribed = rhs.n_w, rhs.prescribed
        D0, _, P0 = self.newton_layout(nw)
        solve_newton = self.taichi_newton(ti, pk, rhs)

        @ti.func
        def contact_forces(model: ti.template(), y: ti.template(), ys: ti.template(),
                           acc: ti.template(), w: ti.template(), p, t_next, xoff, P, trial,
                           c_d, a: ti.template()):
            if ti.static(prescribed):
                for j in range(nw):
                    put(w, p, P0 + j, splat(model.wheels.static_load[j]))
            else:
                for i in range(n):  # the trial state (y is free until the end of the step)
                    put(y, p, i, ld(ys, p, i) + trial * ld(acc, p, i))
                rhs.compressions(model, y, t_next, p, xoff, w, D0)
                rhs.flexibility(model, t_next, xoff, w, p, c_d)
                for j in ti.static(range(nw)):
                    put(w, p, P0 + j, row(P, j))
                solve_newton(model, w, p)
            rhs.respond(model, p, t_next, xoff, w, P0, a)

        return contact_forces

    def taichi_step(self, ti, pk, n, rhs):
        """Newmark's step on every DOF of a pack (see :meth:`Integrator.taichi_step`).

        ``rhs`` also has ``n_w``, ``prescribed`` and the ``@ti.func``: ``effective(model, u,
        ud, p, t, xoff, out, scratch)`` (``A_eff^-1 accel(u, ud, P = 0, t)`` into ``out``),
        ``compressions(model, u, t, p, xoff, work, at)`` (into ``work[p, at + j]``),
        ``law(model, d, j)`` (force and slope of wheel ``j``), ``flexibility(model, t, xoff,
        work, p, c_d)`` (``F`` scaled by ``c_d``, :meth:`operator_coefficients`, into
        ``work[p, 0 ... n_w² - 1]``, row-major) and ``respond(model, p, t, xoff, work, at,
        out)`` (``A_eff^-1 M^-1 B P`` into ``out``, ``P_j`` read from ``work[p, at + j]``).
        Newton is :meth:`taichi_newton`, shared with the other implicit steps
        (:mod:`taichi_rail.hht`)."""
        ld, put = pk.ld, pk.put
        beta, gamma = self.beta, self.gamma
        k_v, k_d = self.operator_factors()
        contact_forces = self.taichi_contact(ti, pk, n, rhs)

        @ti.func
        def step(model: ti.template(), state: ti.template(), work: ti.template(), p, s, t,
                 t_next, dt, P, xoff):
            newmark(model, state.y, state.v, state.a_prev, work.ys, work.vs, work.acc,
                    work.newton, p, s, t, t_next, dt, P, xoff)

        @ti.func
        def newmark(model: ti.template(), y: ti.template(), v: ti.template(),
                    a: ti.template(), ys: ti.template(), vs: ti.template(),
                    acc: ti.template(), w: ti.template(), p, s, t, t_next, dt, P, xoff):
            c_v = k_v * dt  # operator_coefficients(dt), in the kernel's float type
            c_d = k_d * dt * dt
            if s == 0:  # the accelerations of the initial state
                rhs.accel(model, y, v, p, P, t, xoff, a)
            for i in range(n):
                ai = ld(a, p, i)
                put(ys, p, i, ld(y, p, i) + dt * ld(v, p, i) + ((0.5 - beta) * dt * dt) * ai)
                put(vs, p, i, ld(v, p, i) + ((1.0 - gamma) * dt) * ai)
            rhs.effective(model, ys, vs, p, t_next, xoff, acc, a)
            contact_forces(model, y, ys, acc, w, p, t_next, xoff, P, c_d, c_d, a)
            for i in range(n):
                ai = ld(acc, p, i) + ld(a, p, i)
                put(a, p, i, ai)
                put(y, p, i, ld(ys, p, i) + c_d * ai)
                put(v, p, i, ld(vs, p, i) + c_v * ai)

        return step

    def one_step_matrix(self, Ak, Ac, dt):
        """The matrix on ``(q, q', q'')`` (3n) of the linear step (no contact forces)."""
        n = Ak.shape[0]
        beta, gamma = self.beta, self.gamma
        S = np.eye(n) + gamma * dt * Ac + beta * dt * dt * Ak
        Si = np.linalg.inv(S)
        I, Z = np.eye(n), np.zeros((n, n))
        # predictor rows on (q, q', q'')
        ys = np.hstack([I, dt * I, (0.5 - beta) * dt * dt * I])
        vs = np.hstack([Z, I, (1.0 - gamma) * dt * I])
        a_new = -Si @ (Ak @ ys + Ac @ vs)
        return np.vstack([ys + beta * dt * dt * a_new, vs + gamma * dt * a_new, a_new])


INTEGRATORS: dict[str, Integrator] = {"rk4": RK4(), "zhai": Zhai(), "newmark": Newmark()}
"""The integrators by campaign name."""


def get_integrator(name: str | Integrator) -> Integrator:
    """The integrator called ``name`` (``"rk4"``, ``"zhai"`` or ``"newmark"``), or ``name``
    itself."""
    if isinstance(name, Integrator):
        return name
    if name not in INTEGRATORS:
        raise ModelError("run.integrator", name, f"one of {sorted(INTEGRATORS)}")
    return INTEGRATORS[name]


STABLE_TOLERANCE = 1e-9
"""A spectral radius up to ``1 + STABLE_TOLERANCE`` counts as stable (an undamped mode of
Zhai's method sits on the unit circle, computed to round-off)."""


def first_exit(growth: Callable[[np.ndarray], np.ndarray], n: int, h_max: float,
               scan: int = 400, iterations: int = 48) -> np.ndarray:
    """Per mode, the first ``h`` in ``(0, h_max]`` where ``growth(h) > 1`` (``h_max`` if
    none), (n,): a scan of ``scan`` points, then bisection of the first unstable interval.

    ``growth(h)`` maps per-mode values ``h`` (n,) to the growth factors (n,)."""
    grid = np.linspace(0.0, h_max, scan + 1)[1:]
    unstable = np.stack([growth(np.full(n, h)) > 1.0 + STABLE_TOLERANCE for h in grid])
    first = np.where(unstable.any(axis=0), np.argmax(unstable, axis=0), scan)
    lo = np.where(first > 0, grid[np.maximum(first - 1, 0)], 0.0)
    hi = np.where(first < scan, grid[np.minimum(first, scan - 1)], h_max)
    open_ = first < scan
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        bad = growth(mid) > 1.0 + STABLE_TOLERANCE
        hi = np.where(open_ & bad, mid, hi)
        lo = np.where(open_ & ~bad, mid, lo)
    return np.where(open_, lo, h_max)


_BOUNDS: dict[str, float] = {}
VERIFY_MAX_DOFS = 600
"""Largest system whose one-step matrix :func:`step_bound` checks densely (3n for Zhai)."""


def state_eigenvalues(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Eigenvalues [1/s] (2n,) of ``[[0, I], [-M^-1 K, -M^-1 C]]``: ``lambda² M + lambda C +
    K = 0``."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    return np.linalg.eigvals(A)


def step_bound(M: np.ndarray, C: np.ndarray, K: np.ndarray,
               integrator: str | Integrator) -> float:
    """The largest time step [s] for which ``integrator`` is stable on the damped linear
    system ``M q'' + C q' + K q = 0`` (n, n each).

    Every eigenvalue ``lambda`` of the state matrix must have ``lambda dt`` in the method's
    stability region: ``dt <= min mode_limits(lambda) / |lambda|`` (modes with ``Re lambda
    > 0`` are taken on the imaginary axis: the integrator cannot make them decay). Where
    that is exact only for classical damping (Zhai) the result is checked on the whole
    one-step matrix (:func:`amplification_matrix`, up to :data:`VERIFY_MAX_DOFS` DOFs) and
    lowered by 2 % steps until its spectral radius is ``<= 1``. Cached by the matrices'
    bytes (a case plans the same system for every chunk).
    """
    integ = get_integrator(integrator)
    key = hashlib.sha1(b"".join(np.ascontiguousarray(a, dtype=float).tobytes()
                                for a in (M, C, K)) + repr(integ).encode()).hexdigest()
    if key in _BOUNDS:
        return _BOUNDS[key]
    lam = state_eigenvalues(M, C, K)
    scale = np.max(np.abs(lam))
    lam = lam[(lam.imag >= 0.0) & (np.abs(lam) > 1e-9 * scale)]
    lam = np.where(lam.real > 0.0, 1j * lam.imag, lam)
    lam = lam[np.abs(lam) > 0.0]
    dt = float(np.min(integ.mode_limits(lam) / np.abs(lam)))
    if not integ.modal_bound_is_exact and M.shape[0] <= VERIFY_MAX_DOFS:
        for _ in range(100):
            G = amplification_matrix(M, C, K, integ, dt)
            if np.max(np.abs(np.linalg.eigvals(G))) <= 1.0 + STABLE_TOLERANCE:
                break
            dt *= 0.98
    _BOUNDS[key] = dt
    return dt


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
    """``dt = safety * limit / omega_max`` [s] for a known undamped ``omega_max`` [rad/s]
    (the radius rule alone: :func:`step_bound` also covers damping)."""
    if not 0 < safety <= 1:
        raise ValueError(f"safety = {safety!r} is not allowed: expected 0 < safety <= 1")
    return safety * get_integrator(integrator).limit / omega_max


def check_dt_against(dt: float, bound: float, integrator: str | Integrator) -> float:
    """Return ``dt`` [s] if ``0 < dt <= bound`` [s], the integrator's stability bound.

    Raises
    ------
    ModelError
        With key ``"run.dt"``, naming the bound and the integrator.
    """
    integ = get_integrator(integrator)
    if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and 0 < dt <= bound):
        raise ModelError("run.dt", dt,
                         f"a time step 0 < dt <= {quoted_bound(bound)} s, the stability bound of "
                         f"{integ.name} on the damped linearised system (every mode inside "
                         f"the method's stability region); dt = 'auto' picks {DEFAULT_SAFETY} "
                         "of it")
    return float(dt)


def quoted_bound(bound: float, digits: int = 4) -> str:
    """``bound`` [s] to ``digits`` significant digits, rounded **down**: the quoted value
    itself passes the check (``f"{bound:.4g}"`` rounded 1.23456e-4 up to 0.0001235, which
    was then refused)."""
    if not math.isfinite(bound) or bound <= 0:
        return f"{bound:g}"
    exponent = math.floor(math.log10(bound)) - (digits - 1)
    units = math.floor(bound / 10.0 ** exponent)
    while units > 0 and float(f"{units}e{exponent}") > bound:  # the division's round-off
        units -= 1
    return f"{float(f'{units}e{exponent}'):.{digits}g}"


def check_dt_for(dt: float, omega_max: float, integrator: str | Integrator) -> float:
    """:func:`check_dt_against` the radius rule ``limit / omega_max`` [s] alone."""
    return check_dt_against(dt, get_integrator(integrator).limit / omega_max, integrator)


def stable_dt(lin: LinearSystem, integrator: str | Integrator,
              safety: float = DEFAULT_SAFETY) -> float:
    """``dt = safety * step_bound`` [s] of the linearised system (module docstring)."""
    if not 0 < safety <= 1:
        raise ValueError(f"safety = {safety!r} is not allowed: expected 0 < safety <= 1")
    return safety * system_step_bound(lin, integrator)


def check_dt(dt: float, lin: LinearSystem, integrator: str | Integrator) -> float:
    """:func:`check_dt_against` the damped bound :func:`system_step_bound` of ``lin``."""
    return check_dt_against(dt, system_step_bound(lin, integrator), integrator)


def system_step_bound(lin: LinearSystem, integrator: str | Integrator,
                      hertz_factor: float = 1.0) -> float:
    """The stability bound [s] of ``integrator`` on the linearised system ``lin`` with its
    Hertz springs scaled by ``hertz_factor`` [-]: the smaller of the radius rule
    ``limit / omega_max`` and :func:`step_bound` of the damped system."""
    if hertz_factor != 1.0:
        lin = replace(lin, k_H=lin.k_H * hertz_factor)
    integ = get_integrator(integrator)
    M, C, K = linearised_matrices(lin)
    return min(integ.limit / max_frequency(lin), step_bound(M, C, K, integ))


def amplification_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray,
                         integrator: str | Integrator, dt: float) -> np.ndarray:
    """One-step matrix of ``integrator`` on ``M q'' + C q' + K q = 0``.

    The state is ``(q, q')`` for RK4 (2n) and ``(q, q', q''_-)`` for Zhai (3n):
    :meth:`Integrator.one_step_matrix` of ``M^-1 K`` and ``M^-1 C``.
    """
    integ = get_integrator(integrator)
    Ak = np.linalg.solve(M, K)
    Ac = np.linalg.solve(M, C)
    return integ.one_step_matrix(Ak, Ac, dt)


def spectral_radius(lin: LinearSystem, integrator: str | Integrator, dt: float) -> float:
    """Spectral radius of the one-step matrix for the linearised damped system at ``dt`` [s];
    ``<= 1`` means the step is stable for it."""
    M, C, K = linearised_matrices(lin)
    G = amplification_matrix(M, C, K, integrator, dt)
    return float(np.max(np.abs(np.linalg.eigvals(G))))
