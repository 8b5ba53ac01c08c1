"""The constant operators of an implicit step of one case at one time step.

An implicit step solves, for the accelerations ``a`` at the end of the step, ``S a = r +
B P`` with a right-hand side ``r`` of the predictor state (Newmark,
:class:`taichi_rail.integrators.Newmark`: ``r = f(y*, v*)``; HHT-α, :mod:`taichi_rail.hht`:
a weighted sum with the start of the step) and the effective matrix ``S = M + c_v C + c_d K``
of the **linear** part of the model, the contact forces ``P`` being found by Newton through
the dynamic flexibility at the contact points (scaled by ``c_d``). The integrator gives
``(c_v, c_d)`` (:meth:`~taichi_rail.integrators.Integrator.operator_coefficients`; Newmark:
``c_v = gamma dt``, ``c_d = beta dt²``), and the operators depend on nothing else of it.
``S`` is constant for a case and a ``dt``: it is factorised here once, on the host, and the
kernel and the numpy reference only apply it.

* The vehicle: ``H_v = (I + c_v A_C + c_d A_K)^-1`` (n_v, n_v), dense, with its
  block structure (a train's vehicles are uncoupled: :attr:`ImplicitOperators.ranges`), and
  ``H_v W`` (n_v, n_w), the acceleration per newton of each contact force.
* A co-moving track (lumped mass; rigid, discrete masses, the convected FD beam):
  ``A_t = I + c_v M^-1 C + c_d M^-1 K`` in banded factor storage
  (:func:`taichi_rail.band_storage.triangular_factor`; the convected beam's is non-symmetric), and
  the track part of the flexibility, constant (the contact DOFs do not move).
* A fixed mesh (consistent mass): the banded Cholesky factor of ``S_t = M + c_v C_s +
  c_d K_s`` with **every support element active at its nominal stiffness and damping**
  (ballast factor 1, no lift-off) and the dense ``S_t^-1`` (n_t, n_t), from which the kernel
  forms the flexibility between the wheels wherever they are on the mesh.

Support elements that differ from the nominal ones (a hung sleeper, a pad or ballast
element lifted off, per-sleeper variability) are exact in the forces, which the step
evaluates at the predictor state, and enter the effective matrix at their nominal value:
the step is then Newmark's on the true model with the mass raised by ``c_d (K_nominal
- K_true)`` on those DOFs, a perturbation of second order in ``dt`` (a hung sleeper at
``dt = 1e-4`` s: 0.2 % of the sleeper's mass), stable while the true support is not
stiffer than the nominal one (docs/model.md §7).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy.sparse import csgraph, csr_matrix

from .band_storage import from_band, triangular_factor

CACHE_SIZE = 8
"""Operators kept per process (a case runs many segments and chunks at one ``dt``)."""

_CACHE: OrderedDict[tuple, tuple[Any, ImplicitOperators]] = OrderedDict()


@dataclass(frozen=True)
class ImplicitOperators:
    """An implicit step's constant operators of one model at one ``dt`` (module docstring).

    Attributes
    ----------
    c_v, c_d: the integrator's operator coefficients [s], [s²] (Newmark: ``gamma dt`` and
        ``beta dt²``).
    vehicle: ``[H_v | H_v W]`` (n_v, n_v + n_w) [-, 1/kg] (one zero row without vehicle DOFs).
    ranges: per vehicle DOF ``[k_lo, k_hi, w_lo, w_hi]`` (n_v, 4) int32: the columns of its
        vehicle block (where ``A_K``, ``A_C`` and ``H_v`` may be nonzero) and the wheels where
        ``W`` or ``H_v W`` may be nonzero (one zero row without vehicle DOFs).
    track_factor: the track's effective matrix in banded factor storage (n_t, 2 b + 1)
        (co-moving: ``A_t``; fixed mesh: ``S_t``), one zero element without track DOFs.
    track_response: co-moving tracks: ``[F_t | Zᵀ]`` (n_w, n_w + n_t): the track part of the
        flexibility [m/N per s²] (times ``c_d`` in the kernel) and, per wheel, the
        track's accelerations per newton of its contact force ``Z = A_t^-1 M_t^-1 B``
        [1/kg]; fixed mesh: ``S_t^-1`` (n_t, n_t) [1/kg] (symmetric: row ``d`` is the
        response to a unit load on DOF ``d``).
    effective: the whole ``A_eff^-1`` in acceleration form (n, n): the accelerations at the
        end of the step are ``effective @ accel(y*, v*, P)`` (the numpy reference).
    """

    c_v: float
    c_d: float
    vehicle: np.ndarray
    ranges: np.ndarray
    track_factor: np.ndarray
    track_response: np.ndarray
    effective: np.ndarray


class TrackOperators(NamedTuple):
    """The track's part of :class:`ImplicitOperators`, as a model gives it
    (:meth:`~taichi_rail.time_domain_model.TimeDomainModel.implicit_track`).

    Attributes
    ----------
    factor: :attr:`ImplicitOperators.track_factor`. response:
        :attr:`ImplicitOperators.track_response`. effective: the track block (n_t, n_t) of
        :attr:`ImplicitOperators.effective` (``A_t^-1``; fixed mesh: ``S_t^-1 M``).
    """

    factor: np.ndarray
    response: np.ndarray
    effective: np.ndarray


def operators(model: Any, integrator: Any, dt: float) -> ImplicitOperators:
    """The :class:`ImplicitOperators` of ``model`` (a
    :class:`~taichi_rail.time_domain_model.TimeDomainModel`, either kind) for ``integrator``
    at ``dt`` [s]: those of its operator coefficients ``(c_v, c_d)``
    (:meth:`~taichi_rail.integrators.Integrator.operator_coefficients`), cached by the model
    and the coefficients (the model is kept alive with them, so its ``id`` is not reused;
    two integrators with the same coefficients share them)."""
    c_v, c_d = integrator.operator_coefficients(dt)
    key = (id(model), float(c_v), float(c_d))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is model:
        _CACHE.move_to_end(key)
        return hit[1]
    ops = _build(model, c_v, c_d)
    _CACHE[key] = (model, ops)
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return ops


def _build(model: Any, c_v: float, c_d: float) -> ImplicitOperators:
    # the model is annotated Any: the protocol module names TrackOperators from here, so
    # importing it back would be an import cycle (tests/test_import_graph.py)
    nv, nt = model.n_v, model.n_t
    vehicle, ranges, Hv = _vehicle(model, c_v, c_d)
    track = model.implicit_track(c_v, c_d)
    effective = np.zeros((nv + nt, nv + nt))
    effective[:nv, :nv] = Hv
    effective[nv:, nv:] = track.effective
    return ImplicitOperators(c_v=float(c_v), c_d=float(c_d), vehicle=vehicle, ranges=ranges,
                             track_factor=track.factor, track_response=track.response,
                             effective=effective)


def _vehicle(model: Any, c_v: float, c_d: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nv, nw = model.n_v, model.n_w
    if nv == 0:
        return (np.zeros((1, max(nw, 1))), np.zeros((1, 4), dtype=np.int32),
                np.zeros((0, 0)))
    A_K, A_C, W = np.asarray(model.A_K), np.asarray(model.A_C), np.asarray(model.W)
    Hv = np.zeros((nv, nv))
    ranges = np.zeros((nv, 4), dtype=np.int32)
    for lo, hi in vehicle_blocks(A_K, A_C):
        block = np.eye(hi - lo) + c_v * A_C[lo:hi, lo:hi] + c_d * A_K[lo:hi, lo:hi]
        Hv[lo:hi, lo:hi] = np.linalg.inv(block)
        ranges[lo:hi, 0], ranges[lo:hi, 1] = lo, hi
    HW = Hv @ W
    for i in range(nv):
        wheels = np.flatnonzero((HW[i] != 0.0) | (W[i] != 0.0))
        if wheels.size:
            ranges[i, 2], ranges[i, 3] = wheels[0], wheels[-1] + 1
    return np.ascontiguousarray(np.hstack([Hv, HW])), ranges, Hv


def vehicle_blocks(A_K: np.ndarray, A_C: np.ndarray) -> list[tuple[int, int]]:
    """The vehicle DOFs' uncoupled blocks ``[lo, hi)`` (a train: one per vehicle): the
    connected components of the nonzero pattern of ``A_K`` and ``A_C``, each a contiguous
    range of DOFs (else the whole vehicle is one block)."""
    n = A_K.shape[0]
    pattern = (A_K != 0) | (A_C != 0) | np.eye(n, dtype=bool)
    count, labels = csgraph.connected_components(csr_matrix(pattern | pattern.T),
                                                 directed=False)
    blocks = []
    for c in range(count):
        idx = np.flatnonzero(labels == c)
        if idx[-1] - idx[0] + 1 != idx.size:
            return [(0, n)]
        blocks.append((int(idx[0]), int(idx[-1]) + 1))
    return sorted(blocks)


def banded_track_operators(model: Any, c_v: float, c_d: float) -> TrackOperators:
    """The track operators of a co-moving track (an
    :class:`~taichi_rail.co_moving_model.EnsembleModel`, lumped mass): ``A_t = I + c_v
    M^-1 C + c_d M^-1 K`` in banded factor storage, ``[F_t | Zᵀ]`` and ``A_t^-1``
    (:class:`ImplicitOperators`); placeholders of one element without track DOFs."""
    nv, nt, nw, b = model.n_v, model.n_t, model.n_w, model.band
    if nt == 0:
        return TrackOperators(np.zeros((1, 1)), np.zeros((max(nw, 1), max(nw, 1) + 1)),
                              np.zeros((0, 0)))
    A = (np.eye(nt) + c_v * from_band(np.asarray(model.track_C), nt)
         + c_d * from_band(np.asarray(model.track_K), nt))
    factor = triangular_factor(A, b)
    Ainv = np.linalg.inv(A)
    loads = np.zeros((nt, nw))  # track acceleration per newton of each contact force
    rails = np.zeros((nw, nt))  # the rail displacement under each wheel
    for j in range(nw):
        for s in range(2):
            i = int(model.contact_index[j, s])
            if i >= 0:
                loads[i - nv, j] += model.contact_load[j, s]
                rails[j, i - nv] += model.contact_weight[j, s]
    Z = Ainv @ loads  # (n_t, n_w): the track's accelerations per newton at each wheel
    response = np.ascontiguousarray(np.hstack([rails @ Z, Z.T]))
    return TrackOperators(factor, response, Ainv)


def mesh_track_operators(model: Any, c_v: float, c_d: float) -> TrackOperators:
    """The track operators of a fixed mesh (a
    :class:`~taichi_rail.fixed_mesh_model.MeshEnsembleModel`, consistent mass): the banded
    Cholesky factor of ``S_t = M + c_v C_s + c_d K_s`` with every support element at its
    nominal stiffness and damping, ``S_t^-1`` and ``S_t^-1 M`` (:class:`ImplicitOperators`)."""
    m = model.mesh
    S = m.M + c_v * m.support_damping() + c_d * m.support_stiffness(np.ones(m.n_s))
    factor = triangular_factor(S, m.band)
    Sinv = np.linalg.inv(S)
    return TrackOperators(factor, np.ascontiguousarray(Sinv), Sinv @ m.M)
