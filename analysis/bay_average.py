"""Receptances of the discretely supported ``fe-discrete`` track across a sleeper bay
(docs/model.md §8, "Discretely supported track").

The track side of the bay-averaged prediction: the fixed FE mesh's receptance matrix between
the contact points of a vehicle whose leading wheel stands a distance ``s`` past a sleeper,
at a set of phases ``s`` across one bay with quadrature weights, and the static rail
deflection under the vehicle's static loads as a function of ``s`` (the equivalent
irregularity of the sleeper-passing harmonic). Coupling with the vehicle is done by
``analysis.frequency``.

Receptance: ``R(omega; s)[i, j] = S_i(s)ᵀ (K - omega² M + i omega C)⁻¹ S_j(s)`` [m/N], with
``M, C, K`` the track's own assembled matrices (:meth:`FEDiscreteTrack.assemble`: rail,
pads, sleepers and ballast, every support at its nominal value) and ``S_j`` the consistent
contact vector of wheel ``j`` (the element's shape functions, as the time domain uses);
with the track's ``interior_flexibility`` the static flexibility ``g`` of the loaded
element is added to ``R[i, i]`` (in series with the contact, as in the time domain). The
dynamic stiffness is banded (half-bandwidth 4), so each frequency costs one banded LU with
all ``n_s · n_w`` contact vectors as right-hand sides.

Mesh: the track's own mesh, lengthened by whole bays where the vehicle would come closer
than :data:`END_MARGIN` to a rail end, with the vehicle centred on it (moving_window off: a
fixed mesh). Phases: the contact points cross element boundaries at different ``s`` for
each wheel; the bay is split at all of them and each piece integrated by Gauss-Legendre, so
the average over ``s`` of a function smooth within elements converges quickly
(:func:`bay_phases`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

END_MARGIN = 15.0
"""Smallest distance [m] from a contact point to a rail end on the prediction mesh (the
time domain records no closer than ``record_margin`` = 15 m either; the receptances change
by < 1e-4 from 42 m to 84 m of rail, tests/analysis/test_bay_average.py)."""

GAUSS_POINTS = 4
"""Gauss-Legendre points per piece of the bay (between element boundaries)."""


def bay_phases(bay: float, elements_per_bay: int, wheel_x: np.ndarray,
               points: int = GAUSS_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Phases ``s`` [m] of the leading wheel past a sleeper and their weights (sum 1).

    The bay ``[0, bay)`` is split where any wheel (at ``s + wheel_x[j]``) meets an element
    boundary (multiples of ``bay / elements_per_bay`` past a sleeper); each piece gets
    ``points`` Gauss-Legendre nodes, weighted by its length over ``bay``.

    Parameters
    ----------
    bay: sleeper spacing [m]. elements_per_bay: elements between sleepers [-].
    wheel_x: wheel positions [m], leading at 0, others behind (< 0), (n_w,).
    points: Gauss-Legendre nodes per piece.

    Returns
    -------
    s: (n_s,) [m] in (0, bay). weights: (n_s,) [-], sum 1.
    """
    h = bay / elements_per_bay
    wx = np.asarray(wheel_x, dtype=float)
    cuts = np.mod(np.arange(elements_per_bay)[None, :] * h - wx[:, None], bay).ravel()
    cuts = np.sort(np.concatenate([cuts, [0.0, bay]]))
    keep = np.concatenate([[True], np.diff(cuts) > 1e-9 * bay])
    cuts = cuts[keep]
    if bay - cuts[-1] <= 1e-9 * bay:
        cuts[-1] = bay
    else:
        cuts = np.append(cuts, bay)
    xg, wg = np.polynomial.legendre.leggauss(points)
    lo, hi = cuts[:-1], cuts[1:]
    s = (0.5 * (lo + hi))[:, None] + (0.5 * (hi - lo))[:, None] * xg[None, :]
    w = (0.5 * (hi - lo))[:, None] * wg[None, :] / bay
    return s.ravel(), w.ravel()


@dataclass(frozen=True)
class BayReceptance:
    """Receptances of a fixed FE mesh at the contact points for phases across a bay.

    Attributes
    ----------
    track: the prediction mesh (an :class:`~taichi_rail.tracks.FEDiscreteTrack`).
    phases: (n_s,) [m], the leading wheel's distance past the reference sleeper.
    weights: (n_s,) [-], quadrature weights of the phases over one bay (sum 1).
    points: (n_s, n_w) [m], mesh coordinates of the contact points.
    """

    track: object
    phases: np.ndarray
    weights: np.ndarray
    points: np.ndarray

    @functools.cached_property
    def _band(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        asm = self.track.assemble()
        S = self.track.contact_matrix(self.points.ravel())
        return (asm.half_bandwidth, asm.banded("M"), asm.banded("C"), asm.banded("K"),
                S.astype(complex))

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        """Receptance matrices ``R(omega; s)`` [m/N], (n_omega, n_s, n_w, n_w):
        ``R[k, q, i, j]`` = rail deflection under wheel ``i`` per unit harmonic force at
        wheel ``j``, at frequency ``omega[k]`` [rad/s] and phase ``phases[q]``."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        p, Mb, Cb, Kb, S = self._band
        n_s, n_w = self.points.shape
        Sq = S.reshape(S.shape[0], n_s, n_w)
        out = np.empty((omega.size, n_s, n_w, n_w), dtype=complex)
        for k, w in enumerate(omega):
            X = solve_banded((p, p), Kb - w**2 * Mb + 1j * w * Cb, S, check_finite=False)
            out[k] = np.einsum("nsi,nsj->sij", Sq, X.reshape(Sq.shape))
        if self.interior is not None:  # in series with each contact: its own point only
            i = np.arange(n_w)
            out[:, :, i, i] += self.interior[None]
        return out

    @functools.cached_property
    def interior(self) -> np.ndarray | None:
        """The interior flexibility ``g`` [m/N] at each contact point (n_s, n_w), added to
        the diagonal of ``R`` where the track has ``interior_flexibility`` (else ``None``)."""
        if not getattr(self.track, "interior_flexibility", False):
            return None
        return np.asarray(self.track.local_flexibility(self.points), dtype=float)

    def mean(self, omega: np.ndarray) -> np.ndarray:
        """Bay-averaged receptance ``Σ_q w_q R(omega; s_q)`` [m/N], (n_omega, n_w, n_w)."""
        return np.einsum("q,kqij->kij", self.weights, self(omega))

    def static_deflection(self, loads: np.ndarray) -> np.ndarray:
        """Static rail deflection under each wheel [m], (n_s, n_w), for the static wheel
        loads ``loads`` [N] (n_w,) standing at each phase: ``R(0; s) @ loads``."""
        return np.real(self(np.zeros(1))[0]) @ np.asarray(loads, dtype=float)


def prediction_mesh(track, wheel_x: np.ndarray, margin: float = END_MARGIN):
    """The fixed mesh the prediction uses: ``track`` (moving window off), lengthened by whole
    bays if the vehicle with ``margin`` [m] to either end does not fit on it."""
    wx = np.asarray(wheel_x, dtype=float)
    span = float(wx.max() - wx.min())
    need = math.ceil((span + track.bay + 2.0 * margin) / track.bay - 1e-9)
    n_bays = max(int(track.n_sleepers), need)
    changes = {"length": n_bays * track.bay}
    if getattr(track, "moving_window", False):
        changes["moving_window"] = False
    return dataclasses.replace(track, **changes)


def bay_receptance(track, wheel_x: np.ndarray, points: int = GAUSS_POINTS,
                   margin: float = END_MARGIN) -> BayReceptance:
    """The :class:`BayReceptance` of ``track`` for wheels at ``wheel_x`` [m] (leading at 0).

    The reference sleeper is the one that puts the middle of the wheel group nearest the
    middle of the prediction mesh (:func:`prediction_mesh`); phases from :func:`bay_phases`.
    Results are cached per (track, wheel positions, points, margin).
    """
    wx = tuple(float(v) for v in np.asarray(wheel_x, dtype=float))
    return _bay_receptance(track, wx, int(points), float(margin))


@functools.lru_cache(maxsize=16)
def _bay_receptance(track, wheel_x: tuple[float, ...], points: int,
                    margin: float) -> BayReceptance:
    wx = np.asarray(wheel_x)
    mesh = prediction_mesh(track, wx, margin)
    sleepers = mesh.bay * (0.5 + np.arange(mesh.n_sleepers))
    centre = 0.5 * mesh.length - 0.5 * (wx.max() + wx.min())
    x0 = float(sleepers[np.argmin(np.abs(sleepers - centre))])
    s, w = bay_phases(mesh.bay, mesh.elements_per_bay, wx, points)
    pts = x0 + s[:, None] + wx[None, :]
    return BayReceptance(mesh, s, w, pts)
