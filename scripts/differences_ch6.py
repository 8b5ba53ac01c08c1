"""Reproduce the numbers of docs/differences.md §3-7 (thesis Ch. 6 on ``fe-discrete``).

Each row runs the project (through the campaign path: ``ensembles.api.load_campaign`` and
``ensembles.runner.run_case``) and, where it decides the row, a second calculation written
here from the thesis's equations alone (own numpy assembly of eq 6.2 and the corrected eq 6.4
mass, own moving-contact Newmark integration, own eigen- and static solutions), so that
the project's numbers are checked by something that shares no code with it.

Usage::

    python scripts/differences_ch6.py --row 3 [--quick]
    python scripts/differences_ch6.py            # every row

``--quick`` runs the short versions used by tests/docs/test_differences_ch6.py. All
quantities are SI (N, m, s); "x P_s" is a force over the static wheel load
P_s = 149.0345 kN (docs/model.md §4).

The project runs on the thesis mesh (:data:`THESIS_MESH`: 2 elements per bay, no interior
flexibility), the mesh the own model assembles, so that the two solve the same equations;
the keys ``*_shipped`` run the project's default mesh (4 elements per bay with the interior
flexibility, docs/model.md §5.4), the numbers a user gets.
"""

from __future__ import annotations

import argparse
import functools
import math

import numpy as np
import scipy.linalg as sla

P_S = 149034.5  # bogie-ch6 static wheel load [N] (docs/model.md §4)
BAY = 0.6  # sleeper spacing [m]
GRAVITY = 9.81  # [m/s²]

# Table 6.1 (thesis), SI
E, I_R, G, AREA, KAPPA, MU, RHO = 2.07e11, 2.35e-5, 81.0e9, 7.17e-3, 0.34, 56.0, 7810.0
K_PAD, C_PAD, M_SLEEPER, K_BALLAST, C_BALLAST = 2.8e8, 3.0e4, 250.0, 4.66e7, 4.0e4
EI = E * I_R
# bogie-ch6 (thesis §6.2.3)
M_WHEEL, K_PRIMARY, C_PRIMARY, C_HERTZ = 950.0, 1.5e7, 3.2e3, 1.0e11
FLAT = {"kind": "wheel-flat", "wheel": 0, "length": 0.09, "depth": 0.00093, "radius": 0.40}
SINGLE_WHEEL = {"preset": "coach-2dof", "m_b": 3000.0, "m_w": M_WHEEL, "k_b": K_PRIMARY,
                "c_b": C_PRIMARY, "static_load": P_S}
HUNG_1 = {"kind": "hung-sleeper", "sleepers": [35]}  # x = 21.3 m
HUNG_2 = {"kind": "hung-sleeper", "sleepers": [35, 36]}  # 21.3 and 21.9 m
THESIS_MESH = {"elements_per_bay": 2, "interior_flexibility": False}
"""The thesis's (and the own model's) mesh: 0.3 m elements, nothing between the nodes."""
SHIPPED: dict = {}
"""The project's default mesh (no override)."""


# ----------------------------------------------------------------------------- project
def project_run(*, vehicle: dict | None = None, track: dict | None = None,
                contact: dict | None = None, defect: dict | None = None, speed: float = 40.0,
                distance: float = 11.0, warmup: float = 7.0, size: int = 1,
                run: dict | None = None, plan_hook=None, mesh: dict = THESIS_MESH):
    """One case of the project (campaign path); returns ``(CaseResult, CasePlan)``.

    Defaults are those of ensembles/campaigns/ch6_*.toml: bogie-ch6, fe-discrete (Table 6.1),
    Hertz c_H = 1e11 N/m^1.5, smooth rail, warmup 7 m, the default (implicit) integrator,
    on ``mesh`` (track keys under ``track``'s; :data:`THESIS_MESH` unless told).
    speed [m/s], distance and warmup [m]; the histories are kept at every step.
    """
    from ensembles.api import load_campaign
    from ensembles.case_plan import plan_case
    from ensembles.runner import run_case

    raw = {"campaign": {"name": "differences-ch6", "seed": 6},
           "vehicle": vehicle or {"preset": "bogie-ch6"},
           "track": {"model": "fe-discrete", **mesh, **(track or {})},
           "contact": {"model": "hertz", "c_H": C_HERTZ, **(contact or {})},
           "irregularity": {"psd": "none"},
           "run": {"speed": speed, "distance": distance, "warmup": warmup, **(run or {})},
           "ensemble": {"size": size, "chunk": size},
           "record": {"histories": size, "every": 1}}
    if defect:
        raw["defect"] = [defect]
    camp = load_campaign(raw)
    case = camp.cases[0]
    plan = plan_case(case)
    if plan_hook is not None:
        plan = plan_hook(plan)
    return run_case(case, camp.seed, plan=plan), plan


def _x_lead(res, plan) -> np.ndarray:
    """Leading-wheel position [m] of each history sample."""
    return plan.x_lead0 + res.speed * res.history_time


def _pmax(res, wheel: int | None = None) -> float:
    m = res.summaries["max"][0]
    return float((m.max() if wheel is None else m[wheel]) / P_S)


def _pmin(res) -> float:
    return float(res.summaries["min"][0].min() / P_S)


# ----------------------------------------------------------------------------- independent
@functools.lru_cache(maxsize=32)
def track_matrices(epb: int = 2, length: float = 42.0, mass: str = "consistent",
                   k_factor: float = 1.0, c_factor: float = 1.0, hung: tuple = ()):
    """Own assembly of the Ch. 6 track: rail DOFs (w, θ per node), then one DOF per sleeper.

    Timoshenko stiffness eq 6.2; mass eq 6.4 with the rotary-inertia entries (1,3), (3,1)
    corrected to -36 (docs/model.md §11) (``mass = "consistent"``) or half of each element's
    mass and rotary inertia on each node (``"lumped"``); sleepers at bay/2 + k bay, pads and
    ballast of Table 6.1, ballast stiffness x ``k_factor``, damping x ``c_factor``, both zero
    at the ``hung`` sleepers. Returns a dict of M, C, K [SI], element length ``le`` [m],
    ``n_nodes``, sleeper positions ``xs`` [m], ``phi``.
    """
    le = BAY / epb
    n_el = int(round(length / le))
    nn = n_el + 1
    phi = 12.0 * EI / (KAPPA * G * AREA * le**2)
    k = EI / (le**3 * (1 + phi)) * np.array(
        [[12, 6 * le, -12, 6 * le], [6 * le, le**2 * (4 + phi), -6 * le, le**2 * (2 - phi)],
         [-12, -6 * le, 12, -6 * le], [6 * le, le**2 * (2 - phi), -6 * le, le**2 * (4 + phi)]])
    if mass == "consistent":
        m = (MU * le / 420 * np.array(
            [[156, 22 * le, 54, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
             [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
            + RHO * I_R / (30 * le) * np.array(
            [[36, 3 * le, -36, 3 * le], [3 * le, 4 * le**2, -3 * le, -le**2],
             [-36, -3 * le, 36, -3 * le], [3 * le, -le**2, -3 * le, 4 * le**2]]))
    else:
        m = np.diag([MU * le / 2, RHO * I_R * le / 2, MU * le / 2, RHO * I_R * le / 2])
    xs = BAY * (0.5 + np.arange(int(round(length / BAY))))
    n = 2 * nn + xs.size
    K, M, C = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for e in range(n_el):
        d = np.arange(2 * e, 2 * e + 4)
        K[np.ix_(d, d)] += k
        M[np.ix_(d, d)] += m
    for s, x in enumerate(xs):
        r, q = 2 * int(round(x / le)), 2 * nn + s
        for a, b, sign in ((r, r, 1), (q, q, 1), (r, q, -1), (q, r, -1)):
            K[a, b] += K_PAD * sign
            C[a, b] += C_PAD * sign
        on = 0.0 if s in hung else 1.0
        K[q, q] += K_BALLAST * k_factor * on
        C[q, q] += C_BALLAST * c_factor * on
        M[q, q] += M_SLEEPER
    return {"K": K, "M": M, "C": C, "le": le, "n_nodes": nn, "xs": xs, "phi": phi, "n": n}


def shape_vector(tr: dict, x: float) -> np.ndarray:
    """Rail displacement at ``x`` [m] as a row over the DOFs: the interdependent Timoshenko
    shape functions of the element holding ``x`` (w = N u; also the consistent load)."""
    le, phi = tr["le"], tr["phi"]
    e = min(int(x // le), tr["n_nodes"] - 2)
    xi = (x - e * le) / le
    N = np.array([2 * xi**3 - 3 * xi**2 - phi * xi + 1 + phi,
                  le * (xi**3 - (2 + phi / 2) * xi**2 + (1 + phi / 2) * xi),
                  -2 * xi**3 + 3 * xi**2 + phi * xi,
                  le * (xi**3 - (1 - phi / 2) * xi**2 - (phi / 2) * xi)]) / (1 + phi)
    v = np.zeros(tr["n"])
    v[2 * e:2 * e + 4] = N
    return v


def wheel_on_track(tr: dict, *, speed: float, x0: float, x_end: float, dt: float,
                   x_flat: float | None = None, depth: float = 0.93e-3, flat_length: float = 0.09,
                   bogie_mass: float | None = None, pad_sleeper: int | None = None,
                   c_hertz: float = C_HERTZ) -> tuple[np.ndarray, float]:
    """One wheel (950 kg, primary 1.5e7 N/m / 3.2e3 N s/m, static load P_s) rolling at
    ``speed`` [m/s] from ``x0`` to ``x_end`` [m] on the track ``tr``; average-acceleration
    Newmark with step ``dt`` [s] for track and wheel, the nonlinear Hertz force solved
    exactly each step (bisection-safeguarded Newton). Above the primary: a fixed point
    (``bogie_mass = None``) or a free mass [kg] carrying the rest of P_s as a constant force.
    Start: static equilibrium at ``x0``; no own weight (the track is linear). An eq 6.5 flat
    (first contact at ``x_flat``) is optional. Returns the history ``(n, 2)`` of (x [m],
    P [N]) and the peak pad force [N] at sleeper ``pad_sleeper`` (0 if ``None``).
    """
    K, M, C = tr["K"], tr["M"], tr["C"]
    u = np.linalg.solve(K, P_S * shape_vector(tr, x0))
    v, a = np.zeros_like(u), np.zeros_like(u)
    z = (P_S / c_hertz) ** (2 / 3) + shape_vector(tr, x0) @ u
    z0, zv, za = z, 0.0, 0.0
    zb = vb = ab = 0.0
    lu = sla.lu_factor(M + dt / 2 * C + dt**2 / 4 * K)
    m_eff = M_WHEEL + C_PRIMARY * dt / 2 + K_PRIMARY * dt**2 / 4
    steps = int(round((x_end - x0) / (speed * dt)))
    hist = np.empty((steps, 2))
    node = None if pad_sleeper is None else 2 * int(round(tr["xs"][pad_sleeper] / tr["le"]))
    sdof = None if pad_sleeper is None else 2 * tr["n_nodes"] + pad_sleeper
    pad_max = 0.0
    for i in range(steps):
        x = x0 + speed * dt * (i + 1)
        Nx = shape_vector(tr, x)
        up, vp = u + dt * v + dt**2 / 4 * a, v + dt / 2 * a
        a0 = sla.lu_solve(lu, -C @ vp - K @ up)
        g = sla.lu_solve(lu, Nx)
        zp, zvp = z + dt * zv + dt**2 / 4 * za, zv + dt / 2 * za
        zbp, vbp = ((zb + dt * vb + dt**2 / 4 * ab, vb + dt / 2 * ab) if bogie_mass
                    else (0.0, 0.0))
        A0 = (P_S + K_PRIMARY * zbp + C_PRIMARY * vbp - K_PRIMARY * (zp - z0)
              - C_PRIMARY * zvp) / m_eff
        s = 0.0 if x_flat is None else x - x_flat
        f = depth / 2 * (1 - math.cos(2 * math.pi * s / flat_length)) \
            if x_flat is not None and 0.0 <= s < flat_length else 0.0
        d0 = zp + dt**2 / 4 * A0 - Nx @ (up + dt**2 / 4 * a0) - f
        d1 = dt**2 / 4 * (1 / m_eff + Nx @ g)
        P = _hertz_solve(d0, d1, c_hertz)
        a = a0 + P * g
        u, v = up + dt**2 / 4 * a, vp + dt / 2 * a
        za = A0 - P / m_eff
        z, zv = zp + dt**2 / 4 * za, zvp + dt / 2 * za
        if bogie_mass:
            ab = (-K_PRIMARY * (zbp - (z - z0)) - C_PRIMARY * (vbp - zv)) / bogie_mass
            zb, vb = zbp + dt**2 / 4 * ab, vbp + dt / 2 * ab
        if node is not None:
            pad_max = max(pad_max, K_PAD * (u[node] - u[sdof]) + C_PAD * (v[node] - v[sdof]))
        hist[i] = x, P
    return hist, pad_max


def _hertz_solve(d0: float, d1: float, c_hertz: float) -> float:
    """The P >= 0 with P = c_H max(d0 - d1 P, 0)^1.5 [N] (unique: the right side falls)."""
    if d0 <= 0.0:
        return 0.0
    lo, hi = 0.0, d0 / d1
    P = min(c_hertz * d0**1.5, hi)
    for _ in range(80):
        h = d0 - d1 * P - (P / c_hertz) ** (2 / 3)
        lo, hi = (P, hi) if h > 0 else (lo, P)
        dh = -d1 - (2 / 3) * (P / c_hertz) ** (-1 / 3) / c_hertz if P > 0 else -np.inf
        Pn = P - h / dh
        P = Pn if lo < Pn < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-10 * max(P, 1.0):
            break
    return P


def wheel_track_mode(k_factor: float, x: float, length: float = 12.0) -> tuple[float, float]:
    """Frequency [Hz] and damping ratio [-] of the wheel-on-track mode: the linearised
    wheel (950 kg, primary to a fixed point, k_H = 1.5 c_H^{2/3} P_s^{1/3}) on the track at
    ``x`` [m], the complex mode in 20-300 Hz with the largest share of wheel kinetic energy."""
    tr = track_matrices(2, length, "consistent", k_factor)
    n = tr["n"]
    b = np.zeros(n + 1)
    b[:n], b[n] = -shape_vector(tr, x), 1.0
    K, M, C = (np.zeros((n + 1, n + 1)) for _ in range(3))
    K[:n, :n], M[:n, :n], C[:n, :n] = tr["K"], tr["M"], tr["C"]
    K += 1.5 * C_HERTZ ** (2 / 3) * P_S ** (1 / 3) * np.outer(b, b)
    K[n, n] += K_PRIMARY
    C[n, n] += C_PRIMARY
    M[n, n] = M_WHEEL
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n + 1, n + 1)), np.eye(n + 1)], [-Minv @ K, -Minv @ C]])
    lam, vec = np.linalg.eig(A)
    best = (-1.0, 0.0, 0.0)
    for lm, q in zip(lam, vec.T, strict=True):
        f = abs(lm) / (2 * math.pi)
        if lm.imag <= 0 or not 20.0 < f < 300.0:
            continue
        ew = M_WHEEL * abs(q[n]) ** 2
        share = ew / (ew + float(np.real(np.conj(q[:n]) @ tr["M"] @ q[:n])))
        if share > best[0]:
            best = (share, f, -lm.real / abs(lm))
    return best[1], best[2]


def static_deflection(x: float, hung: tuple = (), k_factor: float = 1.0,
                      loads: tuple = ((0.0, P_S),)) -> float:
    """Own static solution: rail deflection [m] at ``x`` [m] under point loads
    ``(offset from x [m], force [N])``; no own weight."""
    tr = track_matrices(2, 42.0, "consistent", k_factor, 1.0, tuple(hung))
    f = sum(p * shape_vector(tr, x + dx) for dx, p in loads)
    return float(shape_vector(tr, x) @ np.linalg.solve(tr["K"], f))


# ----------------------------------------------------------------------------- rows
def _say(out: dict, key: str, value: float, text: str) -> None:
    out[key] = value
    print(f"  {key:34s} {value:12.4f}   {text}")


def row3(quick: bool = False) -> dict:
    """Wheel flat 90 x 0.93 mm at 40 m/s, first contact over sleeper 30 (18.3 m)."""
    print("row 3: wheel flat peak, 40 m/s, first contact over a sleeper (x P_s; pad kN)")
    out: dict = {}
    res, _ = grid_run()
    _say(out, "project_phase0", float(res.summaries["max"][0, 0] / P_S), "project, 0.3 m el.")
    _say(out, "project_pad_phase0", float(res.outputs["pad_force_max"][0] / 1e3),
         "pad peak [kN], thesis 361")
    dt = 2e-5 if quick else 1e-5
    x0 = 17.8 if quick else 16.3
    h, pad = wheel_on_track(track_matrices(2), speed=40.0, x0=x0, x_end=18.8, dt=dt,
                            x_flat=18.3, pad_sleeper=30)
    _say(out, "independent_phase0", h[:, 1].max() / P_S, "own numpy model, 0.3 m el.")
    _say(out, "independent_pad_phase0", pad / 1e3, "own model pad peak [kN]")
    if quick:
        return out
    r, _ = project_run(defect={**FLAT, "phase": 0.0}, mesh=SHIPPED)
    _say(out, "project_phase0_shipped", _pmax(r, 0),
         f"project, default mesh; pad {r.outputs['pad_force_max'][0] / 1e3:.1f} kN")
    for epb, mass in ((4, "consistent"), (2, "lumped"), (4, "lumped")):
        h, pad = wheel_on_track(track_matrices(epb, 42.0, mass), speed=40.0, x0=x0,
                                x_end=18.8, dt=dt, x_flat=18.3, pad_sleeper=30)
        _say(out, f"independent_{mass}_epb{epb}", h[:, 1].max() / P_S, "own model")
    cases = {"project_epb4": {"track": {"elements_per_bay": 4}},
             "project_eq64_mass": {"track": {"mass_model": "eq-6.4"}},
             "project_rk4": {"run": {"integrator": "rk4"}},
             "project_hertz_linear": {"contact": {"model": "hertz-linear"}},
             "project_cH_0.5e11": {"contact": {"c_H": 0.5e11}},
             "project_cH_2e11": {"contact": {"c_H": 2.0e11}},
             "project_deepest_over_sleeper": {"defect": {**FLAT, "phase": 0.555}},
             "project_depth_x1.5": {"defect": {**FLAT, "phase": 0.0, "depth": 1.395e-3}},
             "project_depth_x2": {"defect": {**FLAT, "phase": 0.0, "depth": 1.86e-3}}}
    for key, kw in cases.items():
        kw = {"defect": {**FLAT, "phase": 0.0}, **kw}
        r, _ = project_run(**kw)
        _say(out, key, _pmax(r, 0), f"pad {r.outputs['pad_force_max'][0] / 1e3:.1f} kN")
    return out


@functools.lru_cache(maxsize=4)
def grid_run(size: int = 6, shipped: bool = False):
    """Project, 40 m/s, phase = "grid" of ``size`` (first contact r 0.6/size m past
    sleeper 30), on the thesis mesh or (``shipped``) the default one."""
    return project_run(defect={**FLAT, "phase": "grid"}, size=size,
                       mesh=SHIPPED if shipped else THESIS_MESH)


def row4(quick: bool = False) -> dict:
    """Peak versus where the flat's first contact falls in the bay, 40 m/s."""
    print("row 4: where in the bay the flat hurts most (40 m/s)")
    out: dict = {}
    size = 6 if quick else 12
    res, plan = grid_run(size)
    peaks = res.summaries["max"][:, 0] / P_S
    phases = BAY * np.arange(size) / size
    x = _x_lead(res, plan)
    lags = np.empty(size)
    for r in range(size):
        near = (x > plan.flat_origin + phases[r]) & (x < plan.flat_origin + phases[r] + 0.5)
        k = int(np.nanargmax(np.where(near, res.history[r, :, 0], -np.inf)))
        lags[r] = x[k] - plan.flat_origin - phases[r]
        print(f"    phase {phases[r]:.2f} m: {peaks[r]:.3f} x P_s, force peak "
              f"{lags[r]:.3f} m after first contact")
    _say(out, "phase_of_max", float(phases[np.argmax(peaks)]), "first contact [m] past sleeper")
    _say(out, "phase_of_min", float(phases[np.argmin(peaks)]), "first contact [m] past sleeper")
    _say(out, "peak_lag_min", float(lags.min()), "force peak after first contact [m]")
    _say(out, "peak_lag_max", float(lags.max()), "force peak after first contact [m]")
    for ph in ((0.15, 0.5) if quick else (0.0, 0.15, 0.3, 0.45, 0.5, 0.55)):
        h, _ = wheel_on_track(track_matrices(2), speed=40.0, x0=17.8 + ph, x_end=18.8 + ph,
                              dt=2e-5, x_flat=18.3 + ph)
        _say(out, f"independent_phase_{ph:.2f}", h[:, 1].max() / P_S, "own model")
    if quick:
        return out
    rs, _ = grid_run(size, shipped=True)
    shipped = rs.summaries["max"][:, 0] / P_S
    for r in range(size):
        _say(out, f"shipped_phase_{phases[r]:.2f}", float(shipped[r]), "project, default mesh")
    _say(out, "phase_of_max_shipped", float(phases[np.argmax(shipped)]), "default mesh")
    _say(out, "phase_of_min_shipped", float(phases[np.argmin(shipped)]), "default mesh")

    def whole_run(p):  # record to the end: six consecutive impacts, as the thesis did
        from dataclasses import replace
        return replace(p, record_to=p.steps)

    r6, p6 = project_run(track={"length": 60.0}, defect={**FLAT, "phase": 0.0},
                         distance=20.6, plan_hook=whole_run)
    x6, h6 = _x_lead(r6, p6), r6.history[0, :, 0]
    for j in range(6):
        xi = p6.flat_origin + 2 * math.pi * 0.40 * j
        m = (x6 > xi - 0.05) & (x6 < xi + 0.5)
        k = int(np.nanargmax(np.where(m, h6, -np.inf)))
        ph = (xi - 0.3) % BAY
        _say(out, f"consecutive_{j}", h6[k] / P_S,
             f"first contact {ph:.3f} m past a sleeper, peak {(x6[k] - 0.3) % BAY:.3f} m past")
    # the thesis's explanation: the steady-state force maxima / minima in the bay
    rs, ps = project_run()
    xs, hs = _x_lead(rs, ps), rs.history[0, :, 0]
    keep = xs > 15.0
    bins = np.floor(((xs[keep] - 0.3) % BAY) / 0.025).astype(int)
    mean = np.array([hs[keep][bins == b].mean() for b in range(24)])
    _say(out, "steady_max_at", 0.025 * (int(np.argmax(mean)) + 0.5), "m past sleeper (lead)")
    _say(out, "steady_min_at", 0.025 * (int(np.argmin(mean)) + 0.5), "m past sleeper (lead)")
    _say(out, "steady_range", (mean.max() - mean.min()) / P_S, "x P_s, bay-averaged")
    return out


def row5(quick: bool = False) -> dict:
    """Ballast stiffness 4 x, smooth track, 40 m/s."""
    print("row 5: ballast 4 x, 40 m/s; sleeper passing 40/0.6 = 66.7 Hz")
    out: dict = {}
    for kf in ((1.0, 4.0) if quick else (1.0, 2.0, 3.0, 4.0, 5.0)):
        for x in (6.3, 6.6):
            f, z = wheel_track_mode(kf, x)
            where = "sleeper" if x == 6.3 else "mid-bay"
            _say(out, f"mode_f_{kf:g}x_{where}", f, "Hz, wheel-on-track mode (own eig)")
            _say(out, f"mode_zeta_{kf:g}x_{where}", z, "damping ratio")
    r, _ = project_run(track={"k_ballast": 4 * K_BALLAST})
    _say(out, "project_4x_max", _pmax(r), "x P_s (thesis 155 kN = 1.04)")
    _say(out, "project_4x_min", _pmin(r), "x P_s")
    if quick:
        return out
    r, _ = project_run(track={"k_ballast": 4 * K_BALLAST}, mesh=SHIPPED)
    _say(out, "project_4x_max_shipped", _pmax(r), f"x P_s, default mesh; min {_pmin(r):.3f}")
    for key, kw in {"project_4x_cb2": {"track": {"k_ballast": 4 * K_BALLAST,
                                                 "c_ballast": 2 * C_BALLAST}},
                    "project_4x_cb4": {"track": {"k_ballast": 4 * K_BALLAST,
                                                 "c_ballast": 4 * C_BALLAST}},
                    "project_4x_84m": {"track": {"k_ballast": 4 * K_BALLAST, "length": 84.0}},
                    "project_4x_84m_long": {"track": {"k_ballast": 4 * K_BALLAST,
                                                      "length": 84.0}, "distance": 32.0},
                    "project_4x_single_wheel": {"track": {"k_ballast": 4 * K_BALLAST},
                                                "vehicle": SINGLE_WHEEL},
                    "project_4x_35mps": {"track": {"k_ballast": 4 * K_BALLAST}, "speed": 35.0},
                    "project_4x_45mps": {"track": {"k_ballast": 4 * K_BALLAST}, "speed": 45.0},
                    "project_2x": {"track": {"k_ballast": 2 * K_BALLAST}},
                    "project_1x": {}}.items():
        r, _ = project_run(**kw)
        _say(out, key, _pmax(r), f"x P_s max; min {_pmin(r):.3f}")
    for cf in (1.0, 4.0):
        h, _ = wheel_on_track(track_matrices(2, 42.0, "consistent", 4.0, cf), speed=40.0,
                              x0=11.0, x_end=22.0, dt=5e-5)
        w = h[h[:, 0] >= 18.0, 1]
        _say(out, f"independent_4x_cb{cf:g}_max", w.max() / P_S, "own model, single wheel, "
             "fixed primary top, 18-22 m")
        _say(out, f"independent_4x_cb{cf:g}_min", w.min() / P_S, "")
    return out


def row6(quick: bool = False) -> dict:
    """One hung sleeper (35, 21.3 m): peak contact force at 20, 40, 60 m/s."""
    print("row 6: one hung sleeper, peak contact force (x P_s)")
    out: dict = {}
    _say(out, "static_sleeper_supported", 1e3 * static_deflection(21.3), "mm, own statics, "
         "149 kN over sleeper 35")
    _say(out, "static_sleeper_hung", 1e3 * static_deflection(21.3, (35,)), "mm, sleeper 35 hung")
    x0, dt = 19.5, (2e-4 if quick else 1e-4)
    for bogie, label in ((None, "fixed"), (3000.0, "free3000kg")):
        for hung in ((), (35,)):
            h, _ = wheel_on_track(track_matrices(2, 42.0, "consistent", 1.0, 1.0, hung),
                                  speed=20.0, x0=x0, x_end=23.0, dt=dt, bogie_mass=bogie)
            w = h[h[:, 0] >= x0 + 1.0, 1]
            _say(out, f"independent_20_{label}_{'hung' if hung else 'steady'}",
                 w.max() / P_S, "own model, single wheel, primary top " + label)
    if quick:
        return out
    for v in (20.0, 40.0):
        for key, kw in (("steady", {}), ("hung", {"defect": HUNG_1})):
            r, _ = project_run(vehicle=SINGLE_WHEEL, speed=v, distance=15.0, **kw)
            _say(out, f"project_single_{v:g}_{key}", _pmax(r), "project, same single wheel")
        h, _ = wheel_on_track(track_matrices(2, 42.0, "consistent", 1.0, 1.0, (35,)),
                              speed=v, x0=8.0, x_end=23.0, dt=1e-4 if v < 30 else 5e-5,
                              bogie_mass=3000.0)
        _say(out, f"independent_single_{v:g}_hung", h[h[:, 0] >= 15.0, 1].max() / P_S,
             "own model, free 3000 kg")
    for v in (20.0, 40.0, 60.0):
        h, _ = wheel_on_track(track_matrices(2, 42.0, "consistent", 1.0, 1.0, (35,)),
                              speed=v, x0=8.0, x_end=23.0, dt=min(1e-4, 2e-3 / v))
        _say(out, f"independent_fixed_{v:g}_hung", h[h[:, 0] >= 15.0, 1].max() / P_S,
             "own model, fixed primary top")
        for key, kw in (("steady", {}), ("hung", {"defect": HUNG_1})):
            r, _ = project_run(speed=v, distance=15.0, **kw)
            _say(out, f"project_bogie_{v:g}_{key}", _pmax(r),
                 f"lead {_pmax(r, 0):.3f}; rail {r.outputs['rail_displacement_max'][0] * 1e3:.3f}"
                 f" mm; moment {r.outputs['rail_moment_max'][0] / 1e3:.1f} kN m")
    heavy = {"preset": "bogie-ch6", "m_b": 3000.0 + 250e3 / GRAVITY, "preload": 0.0}
    for v in (20.0, 40.0):
        r, _ = project_run(vehicle=heavy, speed=v, distance=15.0, defect=HUNG_1)
        _say(out, f"project_preload_as_mass_{v:g}_hung", _pmax(r), "250 kN as 25.5 t of mass")
    r, _ = project_run(speed=40.0, distance=15.0, defect={**HUNG_1, "sleepers": [34]})
    _say(out, "project_bogie_40_hung_sleeper34", _pmax(r), "")
    r, _ = project_run(speed=40.0, distance=15.0, defect=HUNG_1,
                       track={"elements_per_bay": 4})
    _say(out, "project_bogie_40_hung_epb4", _pmax(r), "")
    r, _ = project_run(speed=40.0, distance=15.0, defect=HUNG_1, track={"lift_off": True})
    _say(out, "project_bogie_40_hung_liftoff", _pmax(r), "")
    for v in (20.0, 40.0, 60.0):
        for key, kw in (("steady", {}), ("hung", {"defect": HUNG_1})):
            r, _ = project_run(speed=v, distance=15.0, mesh=SHIPPED, **kw)
            _say(out, f"project_bogie_{v:g}_{key}_shipped", _pmax(r),
                 f"default mesh; lead {_pmax(r, 0):.3f}; rail moment "
                 f"{r.outputs['rail_moment_max'][0] / 1e3:.1f} kN m")
    r, _ = project_run(vehicle=SINGLE_WHEEL, speed=40.0, distance=15.0, defect=HUNG_1,
                       mesh=SHIPPED)
    _say(out, "project_single_40_hung_shipped", _pmax(r), "default mesh, single wheel")
    return out


def row7(quick: bool = False) -> dict:
    """Two hung sleepers: the thesis's 2.7 mm at 60 m/s against statics."""
    print("row 7: deflection under the wheel [mm]; thesis 2.7 mm, '> 3 x steady'")
    out: dict = {}
    bogie = ((0.0, P_S), (-3.0, P_S))
    _say(out, "static_steady_sleeper", 1e3 * static_deflection(21.3, (), loads=bogie),
         "own FE statics, bogie, over a sleeper")
    _say(out, "static_steady_midbay", 1e3 * static_deflection(21.6, (), loads=bogie), "mid-bay")
    _say(out, "static_two_hung", 1e3 * max(static_deflection(x, (35, 36), loads=bogie)
                                           for x in np.arange(21.0, 22.5, 0.15)),
         "max over positions, two hung sleepers")
    # support factor that would make the steady deflection 0.9 mm (thesis: 2.7 mm > 3 x)
    lo, hi = 1.0, 20.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        w = static_deflection(21.6, (), mid, bogie)
        lo, hi = (mid, hi) if w > 0.9e-3 else (lo, mid)
    _say(out, "ballast_factor_for_0.9mm", mid, "x k_ballast for a 0.9 mm steady deflection")
    # Winkler / Hetényi (docs/model.md §10): w = P/(8 EI λ³), M = P/(4 λ)
    lam_m = P_S / (4 * 29e3)
    _say(out, "hetenyi_w_from_29kNm", 1e3 * P_S / (8 * EI * lam_m**3),
         "deflection implied by the thesis's steady 29 kN m")
    lam_w = (P_S / (8 * EI * 0.9e-3)) ** (1 / 3)
    _say(out, "hetenyi_M_from_0.9mm", P_S / (4 * lam_w) / 1e3, "kN m implied by 0.9 mm")
    if quick:
        return out
    for key, kw in (("steady", {}), ("two_hung", {"defect": HUNG_2})):
        r, _ = project_run(speed=60.0, distance=15.0, **kw)
        _say(out, f"project_60_{key}_rail", r.outputs["rail_displacement_max"][0] * 1e3,
             f"mm; moment {r.outputs['rail_moment_max'][0] / 1e3:.1f} kN m; "
             f"P max {_pmax(r):.3f} x P_s")
    r, _ = project_run(speed=40.0, distance=15.0, defect=HUNG_2)
    _say(out, "project_40_two_hung_moment", r.outputs["rail_moment_max"][0] / 1e3,
         "kN m (thesis 177 MPa = 55.8 kN m)")
    for key, kw in (("steady", {}), ("two_hung", {"defect": HUNG_2})):
        r, _ = project_run(speed=60.0, distance=15.0, mesh=SHIPPED, **kw)
        _say(out, f"project_60_{key}_rail_shipped", r.outputs["rail_displacement_max"][0] * 1e3,
             f"mm, default mesh; moment {r.outputs['rail_moment_max'][0] / 1e3:.1f} kN m; "
             f"P max {_pmax(r):.3f} x P_s")
    r, _ = project_run(speed=40.0, distance=15.0, defect=HUNG_2, mesh=SHIPPED)
    _say(out, "project_40_two_hung_moment_shipped", r.outputs["rail_moment_max"][0] / 1e3,
         "kN m, default mesh")
    return out


ROWS = {3: row3, 4: row4, 5: row5, 6: row6, 7: row7}


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--row N`` (3-7, default all), ``--quick``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--row", type=int, choices=sorted(ROWS), help="one row (default: all)")
    ap.add_argument("--quick", action="store_true", help="the short versions (CI)")
    args = ap.parse_args(argv)
    for n in ([args.row] if args.row else sorted(ROWS)):
        ROWS[n](args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
