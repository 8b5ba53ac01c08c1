"""Quasi-infinite Euler beam on a Kelvin foundation in convected coordinates (thesis Ch. 5).

The beam moves with the vehicle (x = X − c t, eq 5.3-5.5):

    EI u'''' + κ u + γ (u̇ − c u') + μ (ü − 2c u̇' + c² u'') = Σ P_j δ(x − x_j).

Finite differences on ``nodes`` evenly spaced nodes over ``length`` (docs/model.md §5.3): nodal mass
μh, the pentadiagonal EI/h³ [1 −4 6 −4 1] stencil with the end rows of eq 5.20, foundation
springs κh (κh/2 at the two end nodes), transmitting (Hetényi) boundary rows eqs 5.18-5.19
with λ = (κ/4EI)^{1/4}, and the convective terms of eq 5.22 with the central differences of
eq 5.23. Choices where the thesis is silent (written down here):

* damping per node γh, halved at the end nodes like the foundation springs;
* at the two end nodes the first and second differences are one-sided (forward/backward),
  the neighbours outside the model being unknown;
* the grid is placed so that the leading wheel sits on a node and the beam is centred on the
  wheels as nearly as that allows; a wheel between nodes takes the rail displacement by
  linear interpolation and spreads its force with the same weights (consistent loads). For
  wheel spacings that are multiples of h every wheel sits on a node.

The frequency domain predicts this track through the receptance of the **infinite** beam
(docs/model.md §8, ``analysis.receptance``); :meth:`BeamFDTrack.matrices` is what the time domain
integrates. Comparing the two measures the finite model's error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ModelError, check_positive
from ..vehicles import GRAVITY
from .base import TrackMatrices, TrackModel, parameter


@dataclass(frozen=True)
class BeamFDTrack(TrackModel):
    """Infinite Euler beam on a Kelvin foundation, seen from the moving vehicle.

    Attributes
    ----------
    EI: bending stiffness [N m²]. mu: mass per length [kg/m]. kappa: foundation stiffness
    [N/m²]. gamma: foundation damping [N s/m²]. length: finite-difference length [m] and
    nodes: node count (docs/model.md §5.3: 20 m / 201 nodes; 40 m / 401 nodes at >= 250 m/s).
    """

    EI: float = parameter(4.5e6, "N m^2", "rail bending stiffness")
    mu: float = parameter(119.0, "kg/m", "track mass per length")
    kappa: float = parameter(4.0e7, "N/m^2", "foundation stiffness per length")
    gamma: float = parameter(1.2e5, "N s/m^2", "foundation damping per length")
    length: float = parameter(20.0, "m", "finite-difference beam length")
    nodes: int = parameter(201, "-", "finite-difference node count")

    model = "beam-fd"
    DEFECTS = ("wheel-flat", "dipped-joint")
    OUTPUTS = ("rail_displacement_max",)
    RECEPTANCE = "infinite-beam"
    BANDED = True
    DEFAULT_INTEGRATOR = "newmark"
    source = "Hegarty 2007 Ch. 5, Table 3.2 (EI erratum: 4.5e6 N m^2, docs/model.md §5.3)"

    def __post_init__(self) -> None:
        check_positive("track.EI", self.EI, "N m^2")
        check_positive("track.mu", self.mu, "kg/m")
        check_positive("track.kappa", self.kappa, "N/m^2")
        check_positive("track.gamma", self.gamma, "N s/m^2", allow_zero=True)
        check_positive("track.length", self.length, "m")
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 5:
            raise ModelError("track.nodes", self.nodes, "an integer >= 5")

    CONDITION_MAX = 1.0e7
    """Largest stiffness ratio ``4 / (λ h)⁴`` (the beam's ``16 EI/h⁴`` over the foundation's
    ``κ``, with ``λ = (κ/4EI)^¼``) a campaign's beam may have. Finer, the static start's
    Newton solve (nonlinear Hertz) stalls above its round-off floor in f64 and the run fails
    after its planning, which costs minutes at 2000 nodes. Measured with loco-2dof: on the
    default beam 1000, 1200 and 1400 nodes converge (ratio 1.1e7, 2.3e7, 4.3e7), 1600, 1800
    and 2000 do not (7.3e7 to 1.8e8); with ``kappa = 1e6`` 300 and 400 nodes converge
    (3.6e6, 1.2e7), 500 and 700 do not (2.8e7, 1.1e8) (docs/campaign.md, "Ranges")."""

    def stiffness_ratio(self) -> float:
        """``4 / (λ h)⁴`` [-]: the beam's largest nodal stiffness over the foundation's
        (the conditioning of its static solve)."""
        return 4.0 / (self.characteristic_wavenumber * self.spacing) ** 4

    def check_conditioning(self) -> None:
        """Refuse a node spacing so fine that :meth:`stiffness_ratio` exceeds
        :data:`CONDITION_MAX` (:class:`ModelError` naming ``track.nodes``)."""
        if self.stiffness_ratio() <= self.CONDITION_MAX:
            return
        h_min = (4.0 / self.CONDITION_MAX) ** 0.25 / self.characteristic_wavenumber
        n_max = int(math.floor(self.length / h_min)) + 1
        while n_max > 5 and replace(self, nodes=n_max).stiffness_ratio() > self.CONDITION_MAX:
            n_max -= 1
        raise ModelError("track.nodes", self.nodes,
                         f"at most {n_max} nodes over track.length = {self.length:g} m with "
                         f"these EI and kappa (a spacing >= {h_min:.3g} m): finer, the beam's "
                         f"stiffness 16 EI/h^4 exceeds the foundation's by "
                         f"{self.stiffness_ratio():.2g} > {self.CONDITION_MAX:.0e} and the "
                         "static start's Newton solve stalls above f64 round-off")

    @property
    def spacing(self) -> float:
        """Node spacing h [m]."""
        return self.length / (self.nodes - 1)

    @property
    def characteristic_wavenumber(self) -> float:
        """λ = (κ / 4EI)^{1/4} [1/m]."""
        return (self.kappa / (4.0 * self.EI)) ** 0.25

    def node_positions(self, wheel_x: np.ndarray) -> np.ndarray:
        """Convected coordinates of the nodes [m] for wheels at ``wheel_x``, (nodes,)."""
        wheel_x = np.asarray(wheel_x, dtype=float)
        h = self.spacing
        centre = 0.5 * (wheel_x.max() + wheel_x.min())
        first = wheel_x[0] + h * np.round((centre - 0.5 * self.length - wheel_x[0]) / h)
        x = first + h * np.arange(self.nodes)
        if wheel_x.min() < x[0] + 2 * h or wheel_x.max() > x[-1] - 2 * h:
            raise ModelError("track.length", self.length,
                             f"> the wheel spread {np.ptp(wheel_x):g} m plus margins: the "
                             "wheels must lie inside the finite-difference beam")
        return x

    def difference_operators(self) -> tuple[np.ndarray, np.ndarray]:
        """First and second difference matrices D1 [1/m], D2 [1/m²] (eq 5.23), (n, n)."""
        n, h = self.nodes, self.spacing
        D1 = np.zeros((n, n))
        D2 = np.zeros((n, n))
        i = np.arange(1, n - 1)
        D1[i, i - 1], D1[i, i + 1] = -0.5 / h, 0.5 / h
        D2[i, i - 1], D2[i, i], D2[i, i + 1] = 1 / h**2, -2 / h**2, 1 / h**2
        D1[0, 0], D1[0, 1] = -1 / h, 1 / h
        D1[-1, -2], D1[-1, -1] = -1 / h, 1 / h
        D2[0, :3] = np.array([1.0, -2.0, 1.0]) / h**2
        D2[-1, -3:] = np.array([1.0, -2.0, 1.0]) / h**2
        return D1, D2

    def static_stiffness(self) -> np.ndarray:
        """Beam + foundation + transmitting-boundary stiffness (eq 5.20) [N/m], (n, n)."""
        n, h, EI = self.nodes, self.spacing, self.EI
        lam = self.characteristic_wavenumber
        K = np.zeros((n, n))
        stencil = np.array([1.0, -4.0, 6.0, -4.0, 1.0])
        for i in range(2, n - 2):
            K[i, i - 2:i + 3] = stencil
        K[0, :3] = [1.0, -2.0, 1.0]
        K[1, :4] = [-2.0, 5.0, -4.0, 1.0]
        K[-1, -3:] = [1.0, -2.0, 1.0]
        K[-2, -4:] = [1.0, -4.0, 5.0, -2.0]
        K *= EI / h**3
        found = np.full(n, self.kappa * h)
        found[[0, -1]] *= 0.5
        K += np.diag(found)
        b11 = 4 * lam**3 * EI + 4 * lam**2 * EI / h + 2 * lam * EI / h**2
        b12 = -2 * lam**2 * EI / h - 2 * lam * EI / h**2
        b22 = 2 * lam * EI / h**2
        for a, b in ((0, 1), (n - 1, n - 2)):
            K[a, a] += b11
            K[a, b] += b12
            K[b, a] += b12
            K[b, b] += b22
        return K

    def matrices(self, wheel_x: np.ndarray, speed: float = 0.0) -> TrackMatrices:
        """M, C, K of eq 5.22 at speed ``speed`` [m/s] (convective terms included)."""
        h = self.spacing
        n = self.nodes
        D1, D2 = self.difference_operators()
        damp = np.full(n, self.gamma * h)
        damp[[0, -1]] *= 0.5
        M = np.eye(n) * self.mu * h
        C = np.diag(damp) - 2.0 * speed * self.mu * h * D1
        K = (self.static_stiffness() - speed * np.diag(damp) @ D1
             + speed**2 * self.mu * h * D2)
        x = self.node_positions(wheel_x)
        wheel_x = np.asarray(wheel_x, dtype=float)
        S = np.zeros((n, wheel_x.size))
        first = np.zeros(wheel_x.size, dtype=int)
        for j, xw in enumerate(wheel_x):
            s = (xw - x[0]) / h
            i = int(np.floor(s + 1e-9))
            f = s - i
            if f < 1e-9:
                S[i, j] = 1.0
            else:
                S[i, j], S[i + 1, j] = 1.0 - f, f
            first[j] = i
        labels = tuple(f"beam.u[{k}]" for k in range(n))
        return TrackMatrices(M, C, K, first, labels, contact_weights=S)

    def n_dof_estimate(self) -> int:
        """``nodes``."""
        return int(self.nodes)

    def gravity_load(self) -> np.ndarray:
        """The own-weight load [N] per node (nodes,).

        The own weight ``mu g`` per metre of the (infinite) beam is a uniform load whose
        exact static response is the uniform offset ``mu g / kappa`` everywhere. The
        transmitting boundary rows model the semi-infinite beam outside the grid, which
        carries its own weight too, so the nodal load is ``K_s 1 mu g / kappa`` (``K_s`` the
        static stiffness): ``mu h g`` at every interior node (the nodal weight), and at the
        two end rows whatever keeps the offset uniform. Without wheels the beam then rests
        at exactly ``mu g / kappa``; with them the wheels' bowl adds to that offset.
        """
        return self.static_stiffness() @ np.full(self.nodes, self.mu * GRAVITY / self.kappa)

    def critical_speed(self) -> float:
        """``c_cr = (4 kappa EI / mu²)^(1/4)`` [m/s], the undamped infinite beam's critical
        speed (Frýba): 475 m/s for the default beam."""
        return float((4.0 * self.kappa * self.EI / self.mu**2) ** 0.25)
