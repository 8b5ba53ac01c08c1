"""The HHT-α implicit integrator (Hilber, Hughes & Taylor 1977): Newmark's step with the
elastic, damping and external forces averaged between the two ends of the step, which damps
the modes the step does not resolve and keeps second order.

With ``M, C, K`` the linear matrices of the vehicle and the track (support elements at
their nominal values, as in :mod:`taichi_rail.implicit`), ``f`` [N] the other forces
(gravity, the supports' differences from nominal, at the state they act on) and ``B P`` the
Hertz contact forces ``P`` [N] (n_w) on the DOFs, the step from ``(y, v, a)`` (displacements
[m], velocities [m/s], accelerations [m/s²]) at ``t`` to ``t+ = t + dt`` [s] is

    ``M a+ + (1 + alpha) (C v+ + K y+) - alpha (C v + K y)
    = (1 + alpha) (f(t+) + B P+) - alpha (f(t) + B P)``,

    ``y+ = y + dt v + dt² ((1/2 - beta) a + beta a+)``,
    ``v+ = v + dt ((1 - gamma) a + gamma a+)``,

with ``alpha`` in ``[-1/3, 0]`` [-], ``beta = (1 - alpha)² / 4`` and ``gamma = 1/2 - alpha``
(Hilber, Hughes & Taylor 1977, "Improved numerical dissipation for time integration
algorithms in structural dynamics", Earthquake Eng. Struct. Dyn. 5, 283-292). The
contact force enters as every other force: ``P+`` at ``t+`` with weight ``1 + alpha`` and
``P``, the force at the start of the step (the contact law of ``y`` at ``t``, as the
runner keeps it), with ``-alpha``. ``alpha = 0`` is Newmark's average acceleration
(:class:`~taichi_rail.integrators.Newmark`).

In acceleration form, with ``accel(y, v, P, t) = M^-1 (f(t) + B P - C v - K y)`` [m/s²]
(the right-hand side the other integrators use), the predictor ``y*, v*`` (the terms
without ``a+``) and ``A_eff = I + c_v M^-1 C + c_d M^-1 K``, ``c_v = (1 + alpha) gamma dt``
[s], ``c_d = (1 + alpha) beta dt²`` [s²] (:meth:`HHTAlpha.operator_coefficients`: the
operators of :mod:`taichi_rail.implicit` are built from them):

1. ``a0 = A_eff^-1 ((1 + alpha) accel(y*, v*, 0, t+) - alpha accel(y, v, P, t))``, the
   trial state ``y* + beta dt² a0`` and its compressions ``delta0`` [m];
2. ``delta(P+) = delta0 - F P+``, ``F = c_d G A_eff^-1 M^-1 Gᵀ`` (n_w, n_w) [m/N] with
   ``c_d = (1 + alpha) beta dt²``: ``beta dt²`` of the update times the weight ``1 +
   alpha`` of ``P+``, Newmark's flexibility at its own ``c_d``; Newton on ``P+ -
   law(delta(P+)) = 0`` (:meth:`Newmark.newton`, the kernel's :meth:`Newmark.taichi_newton`);
3. ``a+ = a0 + (1 + alpha) A_eff^-1 M^-1 B P+``, then ``y+``, ``v+``.

Linear stability (undamped mode, ``h = omega dt``): unconditionally stable for ``alpha`` in
``[-1/3, 0]``, the spectral radius of the one-step matrix falls from 1 at ``h -> 0`` to
``(1 + alpha) / (1 - alpha)`` at ``h -> infinity`` (0.818 at ``alpha = -0.1``), where
Newmark's stays 1; second order for every such ``alpha``.

The integrator is not in :data:`~taichi_rail.integrators.INTEGRATORS` (the campaigns'
``run.integrator``, docs/campaign.md): pass an :class:`HHTAlpha` to
:func:`taichi_rail.reference.advance` or :func:`taichi_rail.kernels.advance`.
"""

# No `from __future__ import annotations`: Taichi reads the annotations of the ``@ti.func``
# stage code below at run time.

from dataclasses import dataclass

import numpy as np

from .integrators import Newmark


@dataclass(frozen=True)
class HHTAlpha(Newmark):
    """HHT-α (module docstring): :class:`Newmark`'s predictor, Newton and operators with the
    forces averaged by ``alpha``.

    Attributes
    ----------
    alpha: the method's parameter [-], in ``[-1/3, 0]`` (0: Newmark's average acceleration;
        more negative: more damping of the unresolved modes). ``beta = (1 - alpha)² / 4``
        and ``gamma = 1/2 - alpha`` follow from it (any values given are replaced).
    """

    name: str = "hht-alpha"
    alpha: float = -0.05

    def __post_init__(self) -> None:
        super().__post_init__()
        if not -1.0 / 3.0 <= self.alpha <= 0.0:
            raise ValueError(f"integrator {self.name}: alpha must be in [-1/3, 0], "
                             f"got {self.alpha}")
        object.__setattr__(self, "beta", 0.25 * (1.0 - self.alpha) ** 2)
        object.__setattr__(self, "gamma", 0.5 - self.alpha)

    def operator_factors(self) -> tuple[float, float]:
        """``((1 + alpha) gamma, (1 + alpha) beta)``: ``A_eff`` of the module docstring."""
        w = 1.0 + self.alpha
        return w * self.gamma, w * self.beta

    work = ("ys", "vs", "acc", "newton", "start")
    """Newmark's arrays and ``start``: ``A_eff^-1 accel(y, v, P, t)``, the start of the
    step's share of the right-hand side."""

    def numpy_step(self, rhs, s, dt, y, v, a_prev, P):
        """The HHT-α step (module docstring) on (R, n) arrays; ``rhs`` as for
        :meth:`Newmark.numpy_step`. With ``alpha = 0`` it does Newmark's operations on the
        same numbers (and its results, bit for bit)."""
        t, t_next = s * dt, (s + 1) * dt
        r = rhs.accel(y, v, P, t)  # the start of the step: accel(y, v, P, t) [m/s²]
        a = r if s == 0 else a_prev
        ops = rhs.ops
        w, alpha = 1.0 + self.alpha, self.alpha
        b_d, g_v = self.beta * dt * dt, self.gamma * dt  # Newmark's update [s²], [s]
        ys = y + dt * v + ((0.5 - self.beta) * dt * dt) * a
        vs = v + ((1.0 - self.gamma) * dt) * a
        E = ops.effective
        a0 = (w * rhs.accel(ys, vs, np.zeros_like(P), t_next) - alpha * r) @ E.T
        Z = E @ rhs.loads(t_next)
        if rhs.prescribed:
            Pn = np.broadcast_to(rhs.static, P.shape).copy()
        else:
            d0 = rhs.compression(ys + b_d * a0, t_next)
            F = -ops.c_d * (rhs.gradient(t_next) @ Z)  # c_d = (1 + alpha) beta dt²
            local = getattr(rhs, "local", None)
            if local is not None:  # an interior flexibility in series: F + diag(g)
                F = F + np.diag(local(t_next))
            Pn = self.newton(d0, F, P, rhs.law, rhs.slope, rhs.static)
        an = a0 + (w * Pn) @ Z.T
        return ys + b_d * an, vs + g_v * an, an

    def taichi_step(self, ti, pk, n, rhs):
        """The HHT-α step on every DOF of a pack (see :meth:`Newmark.taichi_step`, whose
        right-hand side functions and Newton it uses): ``A_eff^-1 accel(y, v, P, t)`` is
        ``effective`` at the start plus ``respond`` to ``P`` there, into ``start``."""
        ld, put = pk.ld, pk.put
        row = pk.row
        nw = rhs.n_w
        beta, gamma = self.beta, self.gamma
        w_new, alpha = 1.0 + self.alpha, self.alpha
        _, k_d = self.operator_factors()
        D0, _, P0 = self.newton_layout(nw)
        contact_forces = self.taichi_contact(ti, pk, n, rhs)

        @ti.func
        def step(model: ti.template(), state: ti.template(), work: ti.template(), p, s, t,
                 t_next, dt, P, xoff):
            hht(model, state.y, state.v, state.a_prev, work.ys, work.vs, work.acc,
                work.newton, work.start, p, s, t, t_next, dt, P, xoff)

        @ti.func
        def hht(model: ti.template(), y: ti.template(), v: ti.template(), a: ti.template(),
                ys: ti.template(), vs: ti.template(), acc: ti.template(), w: ti.template(),
                r: ti.template(), p, s, t, t_next, dt, P, xoff):
            c_d = k_d * dt * dt  # the flexibility's scale, operator_coefficients(dt)
            b_d = beta * dt * dt
            g_v = gamma * dt
            if s == 0:  # the accelerations of the initial state
                rhs.accel(model, y, v, p, P, t, xoff, a)
            for i in range(n):
                ai = ld(a, p, i)
                put(ys, p, i, ld(y, p, i) + dt * ld(v, p, i) + ((0.5 - beta) * dt * dt) * ai)
                put(vs, p, i, ld(v, p, i) + ((1.0 - gamma) * dt) * ai)
            # r = A_eff^-1 accel(y, v, P, t): the forces at the start (a is free now)
            rhs.effective(model, y, v, p, t, xoff, r, a)
            for j in ti.static(range(nw)):
                put(w, p, P0 + j, row(P, j))
            rhs.respond(model, p, t, xoff, w, P0, a)
            for i in range(n):
                put(r, p, i, ld(r, p, i) + ld(a, p, i))
            # a0 = (1 + alpha) A_eff^-1 accel(y*, v*, 0, t+) - alpha r
            rhs.effective(model, ys, vs, p, t_next, xoff, acc, a)
            for i in range(n):
                put(acc, p, i, w_new * ld(acc, p, i) - alpha * ld(r, p, i))
            contact_forces(model, y, ys, acc, w, p, t_next, xoff, P, b_d, c_d, a)
            for i in range(n):
                ai = ld(acc, p, i) + w_new * ld(a, p, i)
                put(a, p, i, ai)
                put(y, p, i, ld(ys, p, i) + b_d * ai)
                put(v, p, i, ld(vs, p, i) + g_v * ai)

        return step

    def one_step_matrix(self, Ak, Ac, dt):
        """The matrix on ``(q, q', q'')`` (3n) of the linear step (no contact forces, no
        ``f``): ``a+ = A_eff^-1 ((1 + alpha) (-Ak y* - Ac v*) - alpha (-Ak y - Ac v))``."""
        n = Ak.shape[0]
        beta, gamma, alpha = self.beta, self.gamma, self.alpha
        w = 1.0 + alpha
        S = np.eye(n) + w * gamma * dt * Ac + w * beta * dt * dt * Ak
        Si = np.linalg.inv(S)
        I, Z = np.eye(n), np.zeros((n, n))
        y0, v0 = np.hstack([I, Z, Z]), np.hstack([Z, I, Z])
        ys = np.hstack([I, dt * I, (0.5 - beta) * dt * dt * I])
        vs = np.hstack([Z, I, (1.0 - gamma) * dt * I])
        a_new = Si @ (w * -(Ak @ ys + Ac @ vs) + alpha * (Ak @ y0 + Ac @ v0))
        return np.vstack([ys + beta * dt * dt * a_new, vs + gamma * dt * a_new, a_new])
