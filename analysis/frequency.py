"""Frequency domain of the linearised vehicle-track system (thesis Ch. 3-4, docs/model.md §8).

The same matrices as the time domain (:func:`taichi_rail.assemble`) with the Hertz law
linearised about each wheel's static load. The irregularity under wheel ``j`` is that under
the leading wheel delayed by ``tau_j = (x_1 - x_j)/c`` (eq 4.4-4.6), so one input ``xi`` drives
all wheels. The contact forces follow from the receptances at the contact points,

    P = -(R_vehicle + R_track + diag(1/k_H))^{-1} e xi,      e_j = exp(-i omega tau_j),

with ``R_vehicle = W^T (K - omega² M + i omega C)^{-1} W`` (W picks the wheel DOFs) and
``R_track`` the track receptance; every DOF is then recovered from ``P``. Responses are per
metre of irregularity at the leading wheel, route frequency Omega [rad/m], omega = c Omega.

Contact-force PSD ``S_P,j(Omega) = |H_P,j(c Omega)|² G(Omega)`` (eq 3.14, 4.11) [N²/(rad/m)];
spectral moments ``m_n = ∫ Omega^n S_P dOmega`` over the PSD band.

Discretely supported track (``fe-discrete``, ``RECEPTANCE = "bay-averaged"``, docs/model.md
§8): the receptance depends on where the wheels stand in a sleeper bay
(:mod:`analysis.bay_average`). The random part is predicted at each phase ``s`` of the bay
and its PSD averaged over the bay, ``S_P = Σ_q w_q |H_P(Omega; s_q)|² G``; the FRFs shown
(:func:`frequency_response`) use the bay-averaged receptance. The deterministic
sleeper-passing harmonic is predicted apart, as the exact periodic steady state of the
linearised vehicle rolling over the periodic mesh
(:func:`analysis.periodic_passing.periodic_sleeper_passing`). :func:`sleeper_passing` keeps
the first-order model it replaced (the variation of the static rail deflection under the
wheels over a bay as an equivalent irregularity, driven through the FRF of the bay-averaged
track), 3-15 % off the time domain at 40-60 m/s, for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import integrate

from taichi_rail.errors import ModelError
from taichi_rail.excitation import TrackPSD
from taichi_rail.system import LinearSystem, System, assemble
from taichi_rail.tracks import TrackModel, receptance_from_matrices

from .passing_harmonics import (  # noqa: F401 - re-exported
    SLEEPER_PASSING_MAX_FREQUENCY,
    SleeperPassingWheel,
    vehicle_receptance,
)
from .peaks import first_peak_exceedance, peak_count, rice_rates, spectral_parameters

RECEPTANCES = ("infinite", "matrices")
"""Values of the ``receptance`` keyword: ``"infinite"`` (default) predicts ``beam-fd`` through
the infinite beam's moving-load receptance (docs/model.md §8); ``"matrices"`` through the receptance
of the finite-difference matrices the time domain integrates (``S^T D(omega)^-1 S``), which
separates the FD model's error from the sampling error of a Monte Carlo run. Tracks other
than ``beam-fd`` always use their matrices."""


def _check_not_prescribed(lin: LinearSystem) -> None:
    """Refuse moving forces (``lin.prescribed``): their contact force is the load."""
    if lin.prescribed:
        raise ModelError("vehicle.preset", "moving-force",
                         "a vehicle with a contact law: moving forces prescribe the contact "
                         "force, which a profile does not change (sigma_P = 0), so there is "
                         "no contact-force spectrum to predict")


def _check_receptance(receptance: str) -> str:
    if receptance not in RECEPTANCES:
        raise ValueError(f"receptance = {receptance!r} is not allowed: expected one of "
                         f"{RECEPTANCES}")
    return receptance


def _banded_solve(mats, omega: np.ndarray) -> np.ndarray:
    """``X = (K - omega² M + i omega C)^-1 S`` for each ``omega`` [rad/s], (n_omega, n_t, n_w)
    [m/N], by a banded LU (``scipy.linalg.solve_banded``): the FD beam's 201-DOF dynamic
    stiffness is pentadiagonal, so this costs O(n) per frequency instead of O(n³)."""
    from scipy.linalg import solve_banded

    from taichi_rail.band_storage import bandwidth, to_band

    b = bandwidth(mats.M, mats.C, mats.K)
    S = mats.contact_matrix.astype(complex)
    Mb, Cb, Kb = (to_band(A, b) for A in (mats.M, mats.C, mats.K))
    n = mats.n_dof
    out = np.empty((omega.size, n, S.shape[1]), dtype=complex)
    for k, w in enumerate(omega):
        D = Kb - w**2 * Mb + 1j * w * Cb  # row storage [i, b + col - i]
        ab = np.zeros((2 * b + 1, n), dtype=complex)  # LAPACK storage [b + row - col, col]
        for q in range(2 * b + 1):
            off = q - b  # col = row + off
            rows = np.arange(max(0, -off), min(n, n - off))
            ab[b - off, rows + off] = D[rows, q]
        out[k] = solve_banded((b, b), ab, S, check_finite=False)
    return out


def bay_averaged(track: TrackModel) -> bool:
    """Whether ``track`` is predicted by bay averaging (``RECEPTANCE = "bay-averaged"``:
    ``fe-discrete``, docs/model.md §8)."""
    return track.RECEPTANCE == "bay-averaged"


def has_prediction(system: System) -> bool:
    """Whether :func:`predict` can predict ``system``: a vehicle with matrices (not moving
    forces) on a track with a frequency-domain model (``RECEPTANCE`` not ``"none"``)."""
    from taichi_rail.vehicles import MovingForces

    return system.track.RECEPTANCE != "none" and not isinstance(system.train, MovingForces)


def uses_analytic_receptance(track: TrackModel, receptance: str = "infinite") -> bool:
    """Whether the prediction uses a closed-form receptance instead of the track's matrices:
    a track whose ``RECEPTANCE`` is ``"infinite-beam"`` (``beam-fd``) is predicted as the
    infinite beam (docs/model.md §8) unless ``receptance="matrices"``."""
    return track.RECEPTANCE == "infinite-beam" and _check_receptance(receptance) == "infinite"


def track_receptance(track: TrackModel, omega: np.ndarray, speed: float,
                     wheel_x: np.ndarray, matrices=None, *,
                     receptance: str = "infinite") -> np.ndarray:
    """Track receptance at the contact points, (n_omega, n_w, n_w) [m/N].

    Co-moving tracks use their own matrices; ``beam-fd`` uses the infinite beam's moving-load
    receptance (docs/model.md §8), or its FD matrices with ``receptance="matrices"``.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if bay_averaged(track):
        from .bay_average import bay_receptance

        return bay_receptance(track, np.asarray(wheel_x, dtype=float)).mean(omega)
    if uses_analytic_receptance(track, receptance):
        from .receptance import receptance_matrix

        R = receptance_matrix(omega, np.asarray(wheel_x, dtype=float), speed=speed,
                              EI=track.EI, mu=track.mu, kappa=track.kappa, gamma=track.gamma)
        return np.asarray(R).reshape(omega.size, wheel_x.size, wheel_x.size)
    mats = matrices if matrices is not None else track.matrices(wheel_x, speed)
    if track.BANDED:  # receptance="matrices": banded, same numbers
        return mats.contact_matrix.T[None] @ _banded_solve(mats, omega)
    return receptance_from_matrices(mats, omega)


@dataclass(frozen=True)
class FrequencyResponse:
    """Complex FRFs per metre of irregularity at the leading wheel.

    Attributes
    ----------
    route_frequency: Omega [rad/m], (n,). omega: c Omega [rad/s], (n,).
    contact_force: dynamic contact force [N/m], (n, n_w).
    vehicle: vehicle DOFs [m/m or rad/m], (n, n_v), labels ``vehicle_labels``.
    rail: rail displacement under each wheel [m/m], (n, n_w).
    excitation: irregularity under each wheel ``e_j`` [m/m], (n, n_w).
    track: co-moving track DOFs [m/m], (n, n_t), or ``None``.
    vehicle_labels: labels of the vehicle DOFs. wheel_dofs: wheel DOF indices, (n_w,).
    """

    route_frequency: np.ndarray
    omega: np.ndarray
    contact_force: np.ndarray
    vehicle: np.ndarray
    rail: np.ndarray
    excitation: np.ndarray
    track: np.ndarray | None
    vehicle_labels: tuple[str, ...]
    wheel_dofs: np.ndarray

    @property
    def wheel_displacement(self) -> np.ndarray:
        """Absolute wheel displacement [m/m], (n, n_w)."""
        return self.vehicle[:, self.wheel_dofs]

    @property
    def relative_displacement(self) -> np.ndarray:
        """Thesis eq 4.1 ``z_w = u + xi - x_w`` per wheel [m/m], (n, n_w)."""
        return self.rail + self.excitation - self.wheel_displacement


FRF_BATCH_BYTES = 256 * 2**20
"""Most memory [bytes] :func:`frequency_response` gives the matrix stacks of one batch of
frequencies (about four complex ``n x n`` matrices per frequency, ``n`` the larger of the
vehicle's and the track's DOFs). All frequencies at once, the moments' 512 nodes of a
1000-vehicle train (2000 DOFs) took 23.5 GB before the OOM killer ended ``predict``.
Each frequency is solved on its own either way, so a batch changes no bit."""


def frequency_response(lin: LinearSystem, track: TrackModel,
                       route_frequency: np.ndarray, *,
                       receptance: str = "infinite") -> FrequencyResponse:
    """FRFs of all DOFs and contact forces at route frequencies ``route_frequency`` [rad/m]
    (``receptance``: see :data:`RECEPTANCES`; moving forces are refused: ``ModelError``),
    in batches of frequencies that keep the matrix stacks within :data:`FRF_BATCH_BYTES`."""
    _check_not_prescribed(lin)
    Om = np.atleast_1d(np.asarray(route_frequency, dtype=float))
    n = max(lin.vehicle.n_dof, lin.track.n_dof if lin.track is not None else 0, 1)
    batch = max(1, int(FRF_BATCH_BYTES // (4 * 16 * n * n)))
    if Om.size <= batch:
        return _frequency_response(lin, track, Om, receptance)
    parts = [_frequency_response(lin, track, Om[i:i + batch], receptance)
             for i in range(0, Om.size, batch)]
    first = parts[0]
    return FrequencyResponse(
        route_frequency=Om, omega=np.concatenate([p.omega for p in parts]),
        contact_force=np.concatenate([p.contact_force for p in parts]),
        vehicle=np.concatenate([p.vehicle for p in parts]),
        rail=np.concatenate([p.rail for p in parts]),
        excitation=np.concatenate([p.excitation for p in parts]),
        track=None if first.track is None else np.concatenate([p.track for p in parts]),
        vehicle_labels=first.vehicle_labels, wheel_dofs=first.wheel_dofs)


def _frequency_response(lin: LinearSystem, track: TrackModel, Om: np.ndarray,
                        receptance: str) -> FrequencyResponse:
    """:func:`frequency_response` at the route frequencies ``Om`` [rad/m] (n,), all at once."""
    w = lin.speed * Om
    v = lin.vehicle
    nw = lin.n_wheels
    D = v.K[None] - w[:, None, None] ** 2 * v.M[None] + 1j * w[:, None, None] * v.C[None]
    W = np.zeros((v.n_dof, nw))
    W[v.wheel_dofs, np.arange(nw)] = 1.0
    DinvW = np.linalg.solve(D, np.broadcast_to(W, (w.size,) + W.shape))  # (n, nv, nw)
    Rv = W.T[None] @ DinvW
    Rt = track_receptance(track, w, lin.speed, v.wheel_x, lin.track, receptance=receptance)
    A = Rv + Rt + np.diag(1.0 / lin.k_H)[None]
    e = np.exp(-1j * w[:, None] * lin.delays[None, :])  # (n, nw)
    P = -np.linalg.solve(A, e[..., None])[..., 0]
    X = -(DinvW @ P[..., None])[..., 0]
    rail = (Rt @ P[..., None])[..., 0]
    track_dofs = None
    if track.BANDED and not uses_analytic_receptance(track, receptance):
        track_dofs = (_banded_solve(lin.track, w) @ P[..., None])[..., 0]
    elif (lin.track is not None and lin.track.n_dof
            and not uses_analytic_receptance(track, receptance)):
        t = lin.track
        Dt = t.K[None] - w[:, None, None] ** 2 * t.M[None] + 1j * w[:, None, None] * t.C[None]
        S = t.contact_matrix
        track_dofs = np.linalg.solve(Dt, (S[None] @ P[..., None]))[..., 0]
    return FrequencyResponse(route_frequency=Om, omega=w, contact_force=P, vehicle=X, rail=rail,
                             excitation=e, track=track_dofs, vehicle_labels=v.dof_labels,
                             wheel_dofs=v.wheel_dofs)


def resonance_route_frequencies(lin: LinearSystem, track: TrackModel | None = None, *,
                                receptance: str = "infinite") -> np.ndarray:
    """Damped natural frequencies of the linearised system divided by c [rad/m].

    From the vehicle on its Hertz springs (and the co-moving track when there is one); used
    as break points of the spectral integrals so that sharp resonances are not missed.
    """
    from taichi_rail.tracks.base import TrackMatrices

    if lin.track is not None and not (track is not None
                                      and uses_analytic_receptance(track, receptance)):
        M, C, K, _, _ = lin.monolithic()
    else:
        nw = lin.n_wheels
        rigid = TrackMatrices(np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
                              np.full(nw, -1), ())
        k_H = lin.k_H
        if track is not None and bay_averaged(track):  # the static track in series
            flex = np.real(np.diagonal(track_receptance(track, np.zeros(1), lin.speed,
                                                        lin.vehicle.wheel_x)[0]))
            k_H = 1.0 / (1.0 / lin.k_H + flex)
        M, C, K, _, _ = LinearSystem(lin.vehicle, rigid, k_H, lin.static_loads, lin.delays,
                                     lin.speed).monolithic()
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    state = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(state)
    wd = np.abs(lam.imag[lam.imag > 0])
    return np.sort(wd) / lin.speed


UNDAMPED_ZETA = 1.0e-8
"""A mode in the excitation band with a damping ratio at or below this has no prediction
(docs/model.md §8, "Lightly damped modes"): an undamped mode has no stationary variance
(the integral of ``|H|² G`` diverges at its pole), the damping ratio of an undamped system
comes out of the eigenvalues as round-off (|zeta| < 1e-13 measured), and at 1e-8 the
transients of a 2 Hz mode at 40 m/s decay over 3e8 m. Above it the adaptive integral
resolves the resonance (1e-9 relative error against a graded-grid reference at 1.7e-9)."""

STATIONARY_SHORTFALL = 0.02
"""``predict`` and ``run`` warn when the Monte Carlo's sigma_P of a case is expected to fall
short of the stationary prediction by more than this fraction through a slowly decaying
mode (:meth:`Mode.shortfall`, docs/model.md §8, "Lightly damped and undamped modes")."""


@dataclass(frozen=True)
class Mode:
    """A mode of the linearised vehicle-track system: natural frequency ``frequency`` [Hz]
    (``|lambda| / 2 pi``), damping ratio ``zeta = -Re(lambda)/|lambda|`` and the route
    frequency of its damped frequency ``route_frequency`` [rad/m]."""

    frequency: float
    zeta: float
    route_frequency: float

    def decay_length(self, speed: float) -> float:
        """Distance travelled while its free vibration decays by e, ``c / (zeta omega_n)``
        [m] (``inf`` undamped)."""
        rate = self.zeta * 2.0 * np.pi * self.frequency
        return float(speed / rate) if rate > 0 else float("inf")

    def shortfall(self, speed: float, warmup: float, window: float) -> float:
        """Expected relative shortfall of a Monte Carlo's sigma_P below the stationary one
        when this mode carries the variance, the realisations start at rest, ``warmup`` [m]
        is discarded and ``window`` [m] recorded: the variance approaches its stationary
        value as ``1 - exp(-2 x / L)`` (L the decay length), so sigma falls short by
        ``L/(4 T) (exp(-2 W/L) - exp(-2 (W + T)/L))`` averaged over the window (to first
        order; docs/model.md §8, where it matches the Monte Carlo to 1-2 %)."""
        L = self.decay_length(speed)
        if not np.isfinite(L):
            return 0.5
        if window <= 0:
            return 0.5 * float(np.exp(-2.0 * warmup / L))
        return float(L / (4.0 * window) * (np.exp(-2.0 * warmup / L)
                                           - np.exp(-2.0 * (warmup + window) / L)))


def _state_eigenvalues(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.linalg.eigvals(np.block([[np.zeros((n, n)), np.eye(n)],
                                       [-Minv @ K, -Minv @ C]]))


def system_modes(lin: LinearSystem, track: TrackModel, band: tuple[float, float] | None = None,
                 *, receptance: str = "infinite") -> tuple[Mode, ...]:
    """The oscillatory modes of the linearised system (state-matrix eigenvalues ``lambda``
    with ``Im lambda > 0``), those whose half-power band ``Omega_n (1 -+ zeta)`` meets
    ``band`` [rad/m] if one is given.

    Co-moving tracks predicted by their matrices: the eigenvalues of the monolithic system
    (:meth:`LinearSystem.monolithic`). Tracks predicted by a receptance (``beam-fd``'s
    infinite beam, ``fe-discrete`` bay-averaged): the vehicle on its Hertz springs in series
    with the track's dynamic stiffness at the mode's own frequency,
    ``Z(omega) = (diag(1/k_H) + R_track(omega))^-1`` split into a stiffness ``Re Z`` and a
    damping ``Im Z / omega`` at the wheel DOFs, iterated on omega from the rigid-track
    mode (the track's damping and radiation enter the mode's zeta)."""
    c = lin.speed
    if lin.track is not None and not (uses_analytic_receptance(track, receptance)
                                      or bay_averaged(track)):
        M, C, K, _, _ = lin.monolithic()
        lam = _state_eigenvalues(M, C, K)
        lam = lam[lam.imag > 0]
    else:
        lam = _contact_modes(lin, track, band, receptance)
    modes = []
    for l_ in lam:
        wn = abs(l_)
        z = float(-l_.real / wn)
        om_n = wn / c
        if band is not None and not (om_n * (1 - abs(z)) <= band[1]
                                     and om_n * (1 + abs(z)) >= band[0]):
            continue
        modes.append(Mode(float(wn / (2 * np.pi)), z, float(l_.imag / c)))
    return tuple(sorted(modes, key=lambda m: m.frequency))


def _contact_modes(lin: LinearSystem, track: TrackModel, band, receptance: str,
                   iterations: int = 6) -> np.ndarray:
    """Eigenvalues of the vehicle on the track's contact impedance (see
    :func:`system_modes`); only modes starting within a factor 2 of ``band`` are iterated."""
    v = lin.vehicle
    nw = lin.n_wheels
    W = np.zeros((v.n_dof, nw))
    W[v.wheel_dofs, np.arange(nw)] = 1.0

    def eig(Z: np.ndarray, w: float) -> np.ndarray:
        K = v.K + W @ np.real(Z) @ W.T
        C = v.C + W @ (np.imag(Z) / w) @ W.T
        lam = _state_eigenvalues(v.M, C, K)
        return lam[lam.imag > 0]

    start = eig(np.diag(lin.k_H).astype(complex), 1.0)
    out = []
    for l0 in start:
        if band is not None and not (band[0] / 2 <= abs(l0) / lin.speed <= 2 * band[1]):
            continue
        lam = l0
        for _ in range(iterations):
            w = max(lam.imag, 1e-9)
            try:
                Rt = track_receptance(track, np.array([w]), lin.speed, v.wheel_x, lin.track,
                                      receptance=receptance)[0]
            except ModelError:  # e.g. the undamped beam above cut-on: predict refuses it
                break
            cand = eig(np.linalg.inv(np.diag(1.0 / lin.k_H) + Rt), w)
            if cand.size == 0:
                break
            lam = cand[np.argmin(np.abs(cand - lam))]
        out.append(lam)
    return np.array(out, dtype=complex)


def undamped_mode(lin: LinearSystem, track: TrackModel, band: tuple[float, float], *,
                  receptance: str = "infinite") -> Mode | None:
    """The least damped mode in ``band`` [rad/m] if its damping ratio is at most
    :data:`UNDAMPED_ZETA` (no stationary variance: :func:`predict` refuses it), else ``None``."""
    if lin.prescribed:  # moving forces: no vehicle modes (predict refuses them apart)
        return None
    modes = system_modes(lin, track, band, receptance=receptance)
    if not modes:
        return None
    worst = min(modes, key=lambda m: m.zeta)
    return worst if worst.zeta <= UNDAMPED_ZETA else None


def undamped_reason(mode: Mode) -> str:
    """One line: why a case with the undamped ``mode`` in its band has no prediction."""
    return (f"undamped mode: the mode at {mode.frequency:.4g} Hz in the excitation band has "
            f"damping ratio zeta = {mode.zeta:.3g}; a stationary variance needs "
            f"zeta > {UNDAMPED_ZETA:g} (docs/model.md §8)")


def slow_modes(lin: LinearSystem, track: TrackModel, band: tuple[float, float],
               warmup: float, window: float, *, receptance: str = "infinite"
               ) -> tuple[tuple[Mode, float], ...]:
    """``(mode, shortfall)`` for the modes in ``band`` whose :meth:`Mode.shortfall` with
    ``warmup`` and recording ``window`` [m] exceeds :data:`STATIONARY_SHORTFALL`: a Monte
    Carlo of them is not yet stationary (docs/model.md §8)."""
    out = []
    for m in system_modes(lin, track, band, receptance=receptance):
        d = m.shortfall(lin.speed, warmup, window)
        if d > STATIONARY_SHORTFALL:
            out.append((m, d))
    return tuple(out)


def sleeper_passing(lin: LinearSystem, track: TrackModel, harmonics: int | None = None
                    ) -> tuple[SleeperPassingWheel, ...]:
    """Sleeper-passing harmonic of every wheel on a discretely supported track (smooth rail).

    First-order (equivalent-irregularity) model, kept for comparison: ``predict`` uses the
    exact periodic steady state (:mod:`analysis.periodic_passing`), which this model misses
    by 3-15 % at 40-60 m/s (bogie-ch6, docs/model.md §8). With the static loads
    ``P_s`` standing at phase ``s`` of the bay the rail under wheel ``j`` deflects
    ``w_j(s) = Σ_k R_jk(0; s) P_s,k``; its variation ``r_j(s) = w_j(s) - mean`` enters the
    Hertz compression exactly as an irregularity does, and, periodic in the bay, has the
    Fourier coefficients ``r_j,n`` (``s = c t``, frequencies ``omega_n = 2 pi n c / bay``).
    The contact-force harmonics are ``P_n = -(R_vehicle + R̄_track + diag(1/k_H))⁻¹ r_n``
    with the bay-averaged receptance ``R̄``. Neglected: the modulation of the receptance
    acting on the dynamic force (second order in the variation) and the load's motion in
    the receptance (frozen receptances).

    ``r_j(s)`` is a polynomial of degree 6 in ``s`` between element boundaries (cubic
    contact vectors on both sides of ``K⁻¹``); its Fourier coefficients are integrated by
    256 Gauss-Legendre points per piece, exact to round-off up to ~100 harmonics.

    Parameters
    ----------
    lin: the linearised system. track: a ``bay-averaged`` track.
    harmonics: how many harmonics to sum; default all up to
        :data:`SLEEPER_PASSING_MAX_FREQUENCY` (at least one).

    Returns
    -------
    One :class:`SleeperPassingWheel` per wheel.
    """
    from .bay_average import bay_receptance

    dense = bay_receptance(track, lin.vehicle.wheel_x, points=256)
    r = dense.static_deflection(lin.static_loads)  # (n_s, nw)
    r = r - np.einsum("q,qj->j", dense.weights, r)[None, :]
    bay = dense.track.bay
    if harmonics is None:
        harmonics = max(1, int(SLEEPER_PASSING_MAX_FREQUENCY * bay / lin.speed))
    n = np.arange(1, harmonics + 1)
    phase = np.exp(-2j * np.pi * n[:, None] * dense.phases[None, :] / bay)  # (nh, n_s)
    rn = np.einsum("hq,q,qj->hj", phase, dense.weights, r)  # complex coefficients (nh, nw)
    w = 2.0 * np.pi * n * lin.speed / bay
    A = (vehicle_receptance(lin, w) + track_receptance(track, w, lin.speed, lin.vehicle.wheel_x)
         + np.diag(1.0 / lin.k_H)[None])
    Pn = -np.linalg.solve(A, rn[..., None])[..., 0]  # (nh, nw)
    amp = 2.0 * np.abs(Pn)
    rms = np.sqrt(0.5 * np.sum(amp**2, axis=0))
    f = lin.speed / bay
    return tuple(SleeperPassingWheel(float(rms[j]), tuple(float(a) for a in amp[:, j]), f,
                                     tuple(float(a) for a in 2.0 * np.abs(rn[:, j])))
                 for j in range(lin.n_wheels))


@dataclass(frozen=True)
class WheelPrediction:
    """Frequency-domain statistics of one wheel's contact force (docs/campaign.md, "predicted").

    Attributes
    ----------
    wheel: index from the front. static: static load [N].
    m0 [N²], m2 [N²/m²], m4 [N²/m⁴]: spectral moments in route frequency (rad/m).
    std: sqrt(m0) [N] (with ``sleeper_passing``: see below).
    zero_crossings_per_m, peaks_per_m: thesis N0 = sqrt(m2/m0) and Np = sqrt(m4/m2)
    (eq 3.18-3.19). bandwidth: beta = sqrt(1 - m2²/(m0 m4)) (eq 3.21).
    zero_upcrossings_per_m_rice, peaks_per_m_rice: Rice's rates sqrt(m2/m0)/2π and
    sqrt(m4/m2)/2π [1/m] (see :func:`analysis.peaks.rice_rates`).
    p_first_peak_exceeds: probability that the largest of N = floor(Np L) peaks exceeds the
    static load by the exceedance level (App. A, the thesis's peak count), if one was asked for.
    p_first_peak_exceeds_rice: the same with Rice's peak count N = floor(Np L / 2π), which
    the Monte Carlo maxima support (tests/ensembles/test_peak_statistics.py).
    sleeper_passing: on a discretely supported track (``fe-discrete``) the deterministic
    sleeper-passing harmonic (:class:`SleeperPassing` of this wheel), else ``None``. Then
    ``std`` [N] is the whole predicted standard deviation about the static load,
    ``sqrt(m0 + sleeper_passing_rms²)`` (what a Monte Carlo's ``std`` measures), and
    ``sigma_P_random = sqrt(m0)`` the random part alone, which ``m0, m2, m4``, the rates,
    the bandwidth and the peak probabilities describe.
    """

    wheel: int
    static: float
    m0: float
    m2: float
    m4: float
    std: float
    zero_crossings_per_m: float
    peaks_per_m: float
    bandwidth: float
    zero_upcrossings_per_m_rice: float
    peaks_per_m_rice: float
    p_first_peak_exceeds: float | None = None
    p_first_peak_exceeds_rice: float | None = None
    sleeper_passing: SleeperPassingWheel | None = None

    @property
    def sigma_P_random(self) -> float:
        """The random part's standard deviation ``sqrt(m0)`` [N]."""
        return float(np.sqrt(self.m0))

    def to_json(self) -> dict:
        """The ``predicted`` mapping of docs/campaign.md (plus the Rice rates; on a
        discretely supported track the ``sigma_P_random`` and ``sleeper_passing_*`` keys)."""
        out = {"std": self.std, "m0": self.m0, "m2": self.m2, "m4": self.m4,
               "zero_crossings_per_m": self.zero_crossings_per_m,
               "peaks_per_m": self.peaks_per_m, "bandwidth": self.bandwidth,
               "zero_upcrossings_per_m_rice": self.zero_upcrossings_per_m_rice,
               "peaks_per_m_rice": self.peaks_per_m_rice}
        if self.sleeper_passing is not None:
            sp = self.sleeper_passing
            out.update({"sigma_P_random": self.sigma_P_random,
                        "sleeper_passing_rms": sp.rms,
                        "sleeper_passing_first_harmonic": sp.amplitudes[0],
                        "sleeper_passing_harmonics": list(sp.amplitudes),
                        "sleeper_passing_frequency": sp.frequency})
        if self.p_first_peak_exceeds is not None:
            out["p_first_peak_exceeds"] = self.p_first_peak_exceeds
            out["p_first_peak_exceeds_rice"] = self.p_first_peak_exceeds_rice
        return out


@dataclass(frozen=True)
class Prediction:
    """A frequency-domain prediction of a case.

    Attributes
    ----------
    wheels: per-wheel statistics. route_frequency: display grid [rad/m], (n,).
    psd: contact-force PSDs on the grid [N²/(rad/m)], (n, n_w) (bay-averaged on
    ``fe-discrete``). response: FRFs on the grid (the bay-averaged receptance there).
    irregularity_psd: G on the grid [m²/(rad/m)], (n,).
    """

    wheels: tuple[WheelPrediction, ...]
    route_frequency: np.ndarray
    psd: np.ndarray
    irregularity_psd: np.ndarray
    response: FrequencyResponse


def bay_averaged_force_power(lin: LinearSystem, track: TrackModel,
                             route_frequency: np.ndarray) -> np.ndarray:
    """``Σ_q w_q |H_P,j(Omega; s_q)|²`` [N²/m²], (n, n_w): the contact-force FRF power per
    metre of irregularity, averaged over the phases ``s_q`` of the wheels in a sleeper bay
    with the track receptance at each phase (:mod:`analysis.bay_average`)."""
    from .bay_average import bay_receptance

    Om = np.atleast_1d(np.asarray(route_frequency, dtype=float))
    w = lin.speed * Om
    br = bay_receptance(track, lin.vehicle.wheel_x)
    Rt = br(w)  # (n, n_s, nw, nw)
    A = vehicle_receptance(lin, w)[:, None] + Rt + np.diag(1.0 / lin.k_H)[None, None]
    e = np.exp(-1j * w[:, None] * lin.delays[None, :])  # (n, nw)
    P = -np.linalg.solve(A, np.broadcast_to(e[:, None, :, None], A.shape[:3] + (1,)))[..., 0]
    return np.einsum("q,kqj->kj", br.weights, np.abs(P) ** 2)


def _moments_integrand(lin, track, psd, receptance):
    def f(s: float) -> np.ndarray:
        Om = np.exp(s)
        if bay_averaged(track):
            S = bay_averaged_force_power(lin, track, np.array([Om]))[0] * float(psd(Om))
            return (Om * S)[:, None] * Om ** np.array([0.0, 2.0, 4.0])[None, :]
        H = frequency_response(lin, track, np.array([Om]),
                               receptance=receptance).contact_force[0]
        S = np.abs(H) ** 2 * float(psd(Om))
        return (Om * S)[:, None] * Om ** np.array([0.0, 2.0, 4.0])[None, :]  # dOmega = Om ds
    return f


def spectral_moments(lin: LinearSystem, track: TrackModel, psd: TrackPSD,
                     epsrel: float = 1e-8, *, receptance: str = "infinite") -> np.ndarray:
    """``m0, m2, m4`` of every wheel's contact force, shape (n_w, 3).

    Adaptive vector quadrature (``scipy.integrate.quad_vec``) in ``ln Omega`` over the PSD
    band, with break points at the system's resonances; each component is normalised by a
    first Gauss-Legendre estimate so that the relative tolerance ``epsrel`` holds for all.
    Moving forces are refused (``ModelError``: their contact force is the load).
    """
    _check_not_prescribed(lin)
    lo, hi = psd.band
    f = _moments_integrand(lin, track, psd, receptance)
    s_lo, s_hi = np.log(lo), np.log(hi)
    xg, wg = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(s_lo, s_hi, 65)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    nodes = (mid[:, None] + half[:, None] * xg[None, :]).ravel()
    weights = (half[:, None] * wg[None, :]).ravel()
    Om = np.exp(nodes)
    if bay_averaged(track):
        S = bay_averaged_force_power(lin, track, Om) * psd(Om)[:, None]
    else:
        H = frequency_response(lin, track, Om, receptance=receptance).contact_force
        S = np.abs(H) ** 2 * psd(Om)[:, None]
    rough = np.einsum("k,kw,kn->wn", weights * Om, S, Om[:, None] ** np.array([0.0, 2, 4]))
    scale = np.where(rough > 0, rough, 1.0)
    res = np.log(resonance_route_frequencies(lin, track, receptance=receptance))
    points = [p for p in res if s_lo < p < s_hi]
    val, _ = integrate.quad_vec(lambda s: f(s) / scale, s_lo, s_hi, epsrel=epsrel,
                                epsabs=1e-14, points=points or None, limit=2000)
    return val * scale


def predict(system: System, psd: TrackPSD, *, exceedance: tuple[float, float] | None = None,
            grid_points: int = 400, receptance: str = "infinite") -> Prediction:
    """Frequency-domain prediction of ``system`` excited by ``psd`` (linearised Hertz).

    Parameters
    ----------
    system: the case. psd: irregularity PSD (its band bounds every integral).
    exceedance: optional ``(above_static [N], distance [m])``: probability that the largest
        peak over ``distance`` exceeds the static load by ``above_static`` (App. A).
    grid_points: number of log-spaced route frequencies of the display grid.
    receptance: ``"infinite"`` (default) or ``"matrices"`` for ``beam-fd``
        (:data:`RECEPTANCES`).

    On ``fe-discrete`` the random part is averaged over the bay and the sleeper-passing
    harmonic is predicted apart (:func:`analysis.periodic_passing.periodic_sleeper_passing`,
    :class:`WheelPrediction`). A mode in the band with a damping ratio at most
    :data:`UNDAMPED_ZETA` is refused (``ModelError``, :func:`undamped_mode`): its variance
    is not stationary.
    """
    _check_receptance(receptance)
    lin = assemble(system)
    mode = undamped_mode(lin, system.track, psd.band, receptance=receptance)
    if mode is not None:
        raise ModelError("vehicle and track damping", mode.zeta,
                         f"a damping ratio > {UNDAMPED_ZETA:g} in every mode of the excitation "
                         f"band ({undamped_reason(mode)})")
    moments = spectral_moments(lin, system.track, psd, receptance=receptance)
    passing = None
    if bay_averaged(system.track):
        from .periodic_passing import periodic_sleeper_passing

        passing = periodic_sleeper_passing(lin, system.track)
    wheels = []
    for j, (m0, m2, m4) in enumerate(moments):
        N0, Np, beta = spectral_parameters(m0, m2, m4)
        up, pk = rice_rates(m0, m2, m4)
        p_exc = p_rice = None
        if exceedance is not None:
            level, distance = exceedance
            p_exc = first_peak_exceedance(level / np.sqrt(m0), beta, peak_count(Np, distance))
            p_rice = first_peak_exceedance(level / np.sqrt(m0), beta, peak_count(pk, distance))
        sp = passing[j] if passing is not None else None
        std = float(np.sqrt(m0)) if sp is None else float(np.sqrt(m0 + sp.rms**2))
        wheels.append(WheelPrediction(j, float(lin.static_loads[j]), float(m0), float(m2),
                                      float(m4), std, N0, Np, beta, up, pk, p_exc,
                                      p_rice, sp))
    grid = np.geomspace(*psd.band, grid_points)
    resp = frequency_response(lin, system.track, grid, receptance=receptance)
    G = psd(grid)
    if bay_averaged(system.track):
        return Prediction(tuple(wheels), grid,
                          bay_averaged_force_power(lin, system.track, grid) * G[:, None], G, resp)
    return Prediction(tuple(wheels), grid, np.abs(resp.contact_force) ** 2 * G[:, None], G, resp)
