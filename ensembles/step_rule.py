"""The accuracy rule of ``run.dt = "auto"`` for the implicit (Newmark) step.

An implicit step has no stability bound, so its step is set by what the results need to
resolve (docs/model.md §7, "Implicit step rule"). ``dt`` is the smallest of:

* **profile**: ``PROFILE_RESOLUTION / (c Omega_max)``, the highest excitation frequency
  of the irregularity band (``Omega_max`` [rad/m], the PSD's upper band edge) resolved to
  ``omega dt <= 0.35``: the trapezoidal rule's phase error ``(omega dt)² / 12`` stays below
  1 %;
* **contact resonance**: ``CONTACT_RESOLUTION / omega_c``, ``omega_c`` the contact
  resonance of wheel, Hertz spring and rail (:func:`contact_resonance`): the highest
  natural frequency of the linearised vehicle-track system among the modes that store at
  least :data:`HERTZ_ENERGY_SHARE` of their strain energy in the Hertz springs. Loss of
  contact, re-contact impacts and wheel flats excite it: at ``omega_c dt = 1`` (6.3 steps
  per period) bogie-ch5 on the beam over a rough ``fra`` profile that lifts the wheels has
  its sigma_P within 0.02 % and its mean maximum within 0.25 % of RK4. On a **discretely
  supported** rail (``fe-discrete``, the track on the bridge) the sleeper passing drives the
  contact resonance steadily through its harmonics, so it must be resolved in frequency:
  ``DISCRETE_SUPPORT_RESOLUTION / omega_c`` (the trapezoidal rule's 1 % phase error; at
  ``omega_c dt = 1`` class-181's sigma_P on the track on the bridge was 5 % off RK4, and a
  wheel flat's impact peak 1.25 %) (``benchmarks/README.md``, "The implicit step");
* **defects**: a wheel flat's contact length or a dipped joint's half length over ``c``,
  divided by :data:`DEFECT_STEPS`;
* **mesh**: on a fixed mesh, the time a wheel takes to cross one element, divided by
  :data:`ELEMENT_STEPS` (the consistent load moves through the shape functions, whose
  derivatives jump at the nodes);
* :data:`DT_MAX`.

Each candidate is reported (:class:`StepChoice`) so that ``plan`` and the report can say
which one set the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from taichi_rail import fixed_mesh_model
from taichi_rail.integrators import linearised_matrices
from taichi_rail.time_domain_model import TimeDomainModel

if TYPE_CHECKING:
    from .case import Case

PROFILE_RESOLUTION = 0.35
"""``omega dt`` [-] at the top of the irregularity band (1 % phase error)."""

CONTACT_RESOLUTION = 1.0
"""``omega_c dt`` [-] at the contact resonance (continuously supported rail, no rail)."""

DISCRETE_SUPPORT_RESOLUTION = 0.35
"""``omega_c dt`` [-] at the contact resonance on a discretely supported rail."""

HERTZ_ENERGY_SHARE = 0.1
"""A mode is a contact mode when its Hertz springs hold at least this share of its strain
energy."""

DEFECT_STEPS = 40
"""Steps over a defect's length (a wheel flat's contact length, a dipped joint's half
length)."""

ELEMENT_STEPS = 10
"""Steps per element crossing on a fixed mesh."""

DT_MAX = 1.0e-3
"""Largest step [s] (a case with nothing fast: moving forces on a bridge)."""


@dataclass(frozen=True)
class StepChoice:
    """The accuracy step and its candidates.

    Attributes
    ----------
    dt: the step [s]. limits: each rule's step [s] by name (``profile``, ``contact``,
    ``defect``, ``mesh``, ``cap``). contact_frequency: ``omega_c / 2 pi`` [Hz] (0 without
    a contact).
    """

    dt: float
    limits: dict[str, float]
    contact_frequency: float

    @property
    def reason(self) -> str:
        """The rule that set ``dt``."""
        return min(self.limits, key=self.limits.get)


def accuracy_dt(case: Case, model: TimeDomainModel, lin: Any) -> StepChoice:
    """The :class:`StepChoice` of a campaign case (module docstring) with its planned
    ``model`` (either kind) and linearised system ``lin`` (co-moving tracks, else
    ``None``)."""
    c = case.system.speed
    limits = {"cap": DT_MAX}
    if case.psd is not None:
        limits["profile"] = PROFILE_RESOLUTION / (c * case.psd.band[1])
    f_c = 0.0
    if not model.prescribed:
        omega = contact_resonance(model, lin)
        f_c = omega / (2.0 * math.pi)
        discrete = case.system.track.discrete_supports
        limits["contact"] = (DISCRETE_SUPPORT_RESOLUTION if discrete
                             else CONTACT_RESOLUTION) / omega
    if case.defects.flats or case.defects.joints:
        limits["defect"] = defect_dt(case)
    limits.update(model.implicit_step_limits(ELEMENT_STEPS))  # "mesh" on a fixed mesh
    return StepChoice(dt=min(limits.values()), limits=limits, contact_frequency=f_c)


def defect_dt(case: Case) -> float:
    """The **defects** rule [s]: the shortest wheel-flat length or dipped-joint half length
    over ``c DEFECT_STEPS``; ``inf`` without defects. Also a cap on the explicit steps of
    ``run.dt = "auto"`` on tracks without discrete supports (``ensembles.case_plan``): on the
    rigid track, the discrete masses and the bare bridge the stability bound alone (1e-4 to
    2e-3 s) would cross a 90 mm flat in a few steps; a discretely supported rail's bound
    (~3e-5 s) is left as it was."""
    lengths = [spec.flat.length for spec in case.defects.flats]
    lengths += [spec.half_length for spec in case.defects.joints]
    if not lengths:
        return math.inf
    return min(lengths) / (case.system.speed * DEFECT_STEPS)


def contact_resonance(model: Any, lin: Any) -> float:
    """``omega_c`` [rad/s]: the highest undamped natural frequency of the linearised system
    (Hertz springs at the static load) among the modes with at least
    :data:`HERTZ_ENERGY_SHARE` of their strain energy in the Hertz springs (the mode of the
    largest share where none reaches it). Symmetric parts of ``M`` and ``K`` (the convected
    beam's non-symmetric speed terms are small below its critical speed); on a fixed mesh
    with the leading wheel at mid-mesh, mid-element, each Hertz spring in series with the
    mesh's interior flexibility there where it has one."""
    if lin is not None:
        M, _, K = linearised_matrices(lin)
        G = model.contact_gradient()
        k = np.asarray(model.k_H, dtype=float)
    else:
        positions = fixed_mesh_model.bound_positions(model)[-1]
        M, _, K = fixed_mesh_model.linearised_matrices(model, positions, series=True)
        G = _mesh_gradient(model, positions)
        k = fixed_mesh_model.contact_stiffness(model, positions, series=True)
    w2, phi = scipy.linalg.eigh(0.5 * (K + K.T), 0.5 * (M + M.T))
    elastic = w2 > 1e-12 * np.max(np.abs(w2))  # rigid-body and round-off modes store none
    w2, phi = w2[elastic], phi[:, elastic]
    hertz = np.sum(k[:, None] * (G @ phi) ** 2, axis=0)
    share = hertz / w2  # phi is M-normalised: phiᵀ K phi = omega²
    contact = share >= HERTZ_ENERGY_SHARE
    if not np.any(contact):
        contact = share == np.max(share)
    return float(np.sqrt(np.max(w2[contact])))


def _mesh_gradient(model: Any, positions: np.ndarray) -> np.ndarray:
    """``d delta / d y`` (n_w, n) with the wheels at mesh coordinates ``positions``."""
    dofs, N, _ = model.mesh.weights_at(positions)
    G = np.zeros((model.n_w, model.n))
    for j in range(model.n_w):
        G[j, model.wheel_dofs[j]] = 1.0
        np.add.at(G[j], model.n_v + dofs[j], -N[j])
    return G
