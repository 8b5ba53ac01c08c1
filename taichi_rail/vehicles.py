"""Planar (vertical) vehicle descriptions, presets and their linear matrices.

A vehicle is a set of rigid bodies (bounce, and pitch when the body has a pitch inertia),
point-mass wheelsets, linear suspension elements between points of two of them, and static
preloads. Conventions (docs/model.md §1, §4):

* vertical displacements are **downward positive** [m];
* longitudinal positions ``x`` are measured forward along the vehicle [m];
* pitch ``theta`` [rad] is positive **nose down**, so a point at ``x`` of a body with centre
  ``x_c`` moves down by ``z + (x - x_c) * theta``;
* gravity ``g = 9.81 m/s²`` acts downward on every mass; a preload is a constant downward
  force [N] applied at a point of a body (e.g. a car body weight carried by a bogie model).

A :class:`Train` is an ordered list of uncoupled vehicles (thesis §7.3) separated by gaps.
:func:`assemble_train` returns the mass, damping and stiffness matrices of all vehicle
degrees of freedom, the constant force vector, and the wheel table with the static wheel
loads from statics on rigid supports.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import ModelError, check_finite, check_plausible, check_positive

GRAVITY = 9.81
"""Gravitational acceleration [m/s²] used by every preset (docs/model.md §4)."""


@dataclass(frozen=True)
class Body:
    """A rigid body of the vehicle.

    Attributes
    ----------
    name: unique name within the vehicle.
    mass: mass [kg].
    pitch_inertia: pitch moment of inertia about the centre of mass [kg m²]; 0 removes the
        pitch degree of freedom (a bounce-only body, as in the 2-DOF models of Ch. 3).
    x: longitudinal position of the centre of mass [m], forward positive.
    """

    name: str
    mass: float
    pitch_inertia: float = 0.0
    x: float = 0.0

    def __post_init__(self) -> None:
        check_positive(f"body {self.name}.mass", self.mass, "kg")
        check_positive(f"body {self.name}.pitch_inertia", self.pitch_inertia, "kg m^2",
                       allow_zero=True)
        check_finite(f"body {self.name}.x", self.x, "m")


@dataclass(frozen=True)
class Wheelset:
    """A wheelset as a point mass in contact with the rail.

    Attributes
    ----------
    name: unique name within the vehicle.
    mass: unsprung mass [kg].
    x: longitudinal position [m], forward positive.
    """

    name: str
    mass: float
    x: float = 0.0

    def __post_init__(self) -> None:
        check_positive(f"wheelset {self.name}.mass", self.mass, "kg")
        check_finite(f"wheelset {self.name}.x", self.x, "m")


@dataclass(frozen=True)
class Suspension:
    """A linear spring and viscous damper in parallel between two points.

    The element acts vertically at longitudinal position ``x`` between body ``upper`` and body
    or wheelset ``lower``; its force is ``k * (w_upper - w_lower) + c * d/dt(...)``.

    Attributes
    ----------
    upper, lower: names of the connected parts.
    x: longitudinal position of the element [m].
    k: stiffness [N/m]. c: viscous damping [N s/m].
    """

    upper: str
    lower: str
    x: float
    k: float
    c: float

    def __post_init__(self) -> None:
        name = f"suspension {self.upper}-{self.lower}"
        check_finite(f"{name}.x", self.x, "m")
        check_positive(f"{name}.k", self.k, "N/m")
        check_positive(f"{name}.c", self.c, "N s/m", allow_zero=True)


@dataclass(frozen=True)
class Preload:
    """A constant downward force [N] on body ``body`` at longitudinal position ``x`` [m]."""

    body: str
    force: float
    x: float = 0.0

    def __post_init__(self) -> None:
        check_finite(f"preload on {self.body}.force", self.force, "N")
        check_finite(f"preload on {self.body}.x", self.x, "m")


@dataclass(frozen=True)
class Vehicle:
    """A planar vehicle: bodies, wheelsets, suspension elements and preloads.

    Attributes
    ----------
    name: preset or user name.
    bodies, wheelsets, suspensions, preloads: the parts (see their classes).
    length: overall length [m] used to space vehicles in a train; ``None`` means the
        wheelbase (distance between the outermost wheelsets).
    c_H: the Hertz constant [N/m^1.5] the source of the preset used, or ``None`` for the
        project default 1.0e11 (docs/model.md §4).
    parameters: the named preset parameters the vehicle was built from (for provenance).
    """

    name: str
    bodies: tuple[Body, ...]
    wheelsets: tuple[Wheelset, ...]
    suspensions: tuple[Suspension, ...]
    preloads: tuple[Preload, ...] = ()
    length: float | None = None
    c_H: float | None = None
    parameters: tuple[tuple[str, float], ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        names = [b.name for b in self.bodies] + [w.name for w in self.wheelsets]
        if len(set(names)) != len(names):
            raise ModelError(f"vehicle {self.name}.parts", names, "unique part names")
        if not self.wheelsets:
            raise ModelError(f"vehicle {self.name}.wheelsets", (), "at least one wheelset")
        body_names = {b.name for b in self.bodies}
        for s in self.suspensions:
            if s.upper not in body_names:
                raise ModelError(f"vehicle {self.name}.suspension.upper", s.upper,
                                 f"one of the bodies {sorted(body_names)}")
            if s.lower not in names or s.lower == s.upper:
                raise ModelError(f"vehicle {self.name}.suspension.lower", s.lower,
                                 "another body or a wheelset of the vehicle")
        for p in self.preloads:
            if p.body not in body_names:
                raise ModelError(f"vehicle {self.name}.preload.body", p.body,
                                 f"one of the bodies {sorted(body_names)}")
        if self.length is not None:
            check_positive(f"vehicle {self.name}.length", self.length, "m", allow_zero=True)
            if self.length < self.wheelbase - 1e-12:
                raise ModelError(f"vehicle {self.name}.length", self.length,
                                 f">= the wheelbase {self.wheelbase:g} m")

    @property
    def wheelbase(self) -> float:
        """Distance between the outermost wheelsets [m]."""
        xs = [w.x for w in self.wheelsets]
        return max(xs) - min(xs)

    @property
    def overall_length(self) -> float:
        """Overall length [m] (``length``, or the wheelbase when not given)."""
        return self.wheelbase if self.length is None else self.length

    @property
    def n_dof(self) -> int:
        """Its degrees of freedom: a bounce per body, a pitch per body with a pitch inertia,
        a bounce per wheelset (the numbering of :func:`assemble_train`)."""
        return (sum(1 + (b.pitch_inertia > 0) for b in self.bodies)
                + len(self.wheelsets))


@dataclass(frozen=True)
class Train:
    """An ordered list of uncoupled vehicles, front first.

    Attributes
    ----------
    vehicles: the vehicles, leading first.
    gaps: ``gaps[i]`` [m] is the clear distance between the rear end of vehicle ``i-1`` and the
        front end of vehicle ``i`` (``gaps[0]`` is ignored and is 0). A vehicle's ends lie
        ``(overall_length - wheelbase) / 2`` outside its outermost wheelsets.
    """

    vehicles: tuple[Vehicle, ...]
    gaps: tuple[float, ...] = ()

    @property
    def n_dof(self) -> int:
        """The train's degrees of freedom (its vehicles', uncoupled)."""
        return sum(v.n_dof for v in self.vehicles)

    def __post_init__(self) -> None:
        if not self.vehicles:
            raise ModelError("train", (), "at least one vehicle")
        gaps = self.gaps or (0.0,) * len(self.vehicles)
        if len(gaps) != len(self.vehicles):
            raise ModelError("train.gap", self.gaps, f"{len(self.vehicles)} gaps, one per vehicle")
        for i, gap in enumerate(gaps):
            if check_positive(f"train[{i}].gap", gap, "m", allow_zero=True) > TRAIN_GAP_MAX:
                raise ModelError(f"train[{i}].gap", gap,
                                 f"a number in [0, {TRAIN_GAP_MAX:g}] [m] (the clear distance "
                                 "between the vehicles of one train)")
        object.__setattr__(self, "gaps", tuple(float(g) for g in gaps))


TRAIN_GAP_MAX = 1000.0
"""Largest gap [m] between the vehicles of a :class:`Train` (``[[train]] gap``): the clear
distance between the vehicles of one train (about 1 m between buffers; 1000 m allows any
spacing within the longest trains). Further apart, the vehicles are different trains; at
1e16 m the wheels' positions lose the metres that part them in floating point
(docs/campaign.md, "Ranges")."""


@dataclass(frozen=True)
class MovingForces:
    """Constant vertical forces moving at the vehicle speed, with no dynamics (docs/model.md §4
    ``moving-force``): the validation load of Frýba's and Warburton's closed forms and of the
    Eurocode's load models, on every track.

    The group is either ``count`` equal forces ``load`` every ``spacing`` metres, or an
    explicit list: ``positions`` [m] (the leading force at 0, the others behind it, strictly
    decreasing) with one force each in ``loads`` [N]. With a list, ``load``, ``count`` and
    ``spacing`` keep their defaults (they are not used).

    Attributes
    ----------
    load: force per axle [N], downward. count: number of forces [-] (>= 1).
    spacing: distance between consecutive forces [m] (>= 0; the leading force at x = 0,
        the others behind it at negative x).
    positions: explicit force positions [m] (``()``: use ``count``/``spacing``).
    loads: explicit forces [N], one per position, downward (``()`` with ``positions``).
    """

    load: float = 100.0e3
    count: int = 1
    spacing: float = 0.0
    positions: tuple[float, ...] = ()
    loads: tuple[float, ...] = ()

    name: ClassVar[str] = "moving-force"
    source: ClassVar[str] = "docs/model.md §4 (validation: constant moving forces, no vehicle DOFs)"

    def __post_init__(self) -> None:
        check_positive("vehicle.load", self.load, "N")
        if (isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer))
                or self.count < 1):
            raise ModelError("vehicle.count", self.count, "an integer >= 1")
        check_positive("vehicle.spacing", self.spacing, "m", allow_zero=True)
        if self.count > 1 and self.spacing == 0.0:
            raise ModelError("vehicle.spacing", self.spacing,
                             "> 0 m when count > 1 (forces at distinct positions)")
        for key in ("positions", "loads"):  # arrays and lists are kept as tuples (hashable)
            value = getattr(self, key)
            if not isinstance(value, tuple):
                if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
                    raise ModelError(f"vehicle.{key}", value, "an array of numbers")
                object.__setattr__(self, key, tuple(value))
        if self.positions or self.loads:
            self._check_list()

    def _check_list(self) -> None:
        """Validate an explicit ``positions``/``loads`` group (see the class docstring)."""
        for key, values in (("vehicle.positions", self.positions),
                            ("vehicle.loads", self.loads)):
            if not values:
                raise ModelError(key, list(values), "a non-empty array of numbers, one per "
                                 "force, given with the other of positions and loads")
        if len(self.positions) != len(self.loads):
            raise ModelError("vehicle.loads", list(self.loads),
                             f"{len(self.positions)} loads [N], one per position "
                             f"(vehicle.positions has {len(self.positions)})")
        if self.count != 1 or self.spacing != 0.0 or self.load != MovingForces.load:
            raise ModelError("vehicle.positions", list(self.positions),
                             "positions and loads without load, count or spacing (one of "
                             "the two ways to give the forces)")
        for i, x in enumerate(self.positions):
            if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
                raise ModelError(f"vehicle.positions[{i}]", x, "a number [m]")
            if not math.isfinite(x):
                raise ModelError(f"vehicle.positions[{i}]", x, "a finite number [m]")
        for i, p in enumerate(self.loads):
            if isinstance(p, bool) or not isinstance(p, (int, float, np.floating, np.integer)):
                raise ModelError(f"vehicle.loads[{i}]", p, "a number [N]")
            check_positive(f"vehicle.loads[{i}]", p, "N")
        if self.positions[0] != 0.0:
            raise ModelError("vehicle.positions[0]", self.positions[0],
                             "0.0: the leading force is at 0 m, the others behind it (< 0)")
        for i in range(1, len(self.positions)):
            if not self.positions[i] < self.positions[i - 1]:
                raise ModelError(f"vehicle.positions[{i}]", self.positions[i],
                                 f"a position < {self.positions[i - 1]!r} m: strictly "
                                 "decreasing from the leading force at 0 (front to rear)")

    @property
    def wheel_x(self) -> np.ndarray:
        """Force positions [m]: ``positions``, or 0, −spacing, −2 spacing, … (n,)."""
        if self.positions:
            return np.array([float(x) for x in self.positions])
        return -float(self.spacing) * np.arange(int(self.count), dtype=float)

    @property
    def static_loads(self) -> np.ndarray:
        """The forces [N] (n,)."""
        if self.loads:
            return np.array([float(p) for p in self.loads])
        return np.full(int(self.count), float(self.load))

    def vehicle_model(self) -> VehicleModel:
        """The forces as a :class:`VehicleModel` without DOFs: empty matrices, every wheel
        DOF ``-1`` (none), the force positions and the loads as static loads."""
        n = self.static_loads.size
        z = np.zeros((0, 0))
        return VehicleModel(M=z, C=z, K=z, force=np.zeros(0), dof_labels=(),
                            wheel_dofs=np.full(n, -1, dtype=np.int64), wheel_x=self.wheel_x,
                            wheel_mass=np.zeros(n), static_loads=self.static_loads,
                            static_displacement=np.zeros(0),
                            vehicle_of_wheel=np.zeros(n, dtype=np.int64))


MOVING_FORCE_PARAMETERS = {
    "load": ("N", "force per axle"), "count": ("-", "number of forces"),
    "spacing": ("m", "distance between consecutive forces"),
}
"""Campaign fields of the ``moving-force`` preset (unit, meaning)."""

MOVING_FORCE_LISTS = {
    "positions": ("m", "explicit force positions: leading at 0, the others behind (< 0), "
                       "strictly decreasing"),
    "loads": ("N", "one force per position"),
}
"""The explicit-list fields of ``moving-force`` (arrays; unit, meaning): instead of
``load``/``count``/``spacing``, never with them."""


@dataclass(frozen=True)
class VehicleModel:
    """Linear matrices of all vehicle degrees of freedom of a train.

    Attributes
    ----------
    M, C, K: mass [kg, kg m²], damping [N s/m] and stiffness [N/m] matrices, shape (n, n).
    force: constant load vector (gravity and preloads) [N, N m], shape (n,).
    dof_labels: a label per degree of freedom, e.g. ``"0:car.z"``, ``"0:car.theta"``.
    wheel_dofs: index of each wheelset's displacement in the DOF vector, shape (n_w,),
        wheels ordered front to rear.
    wheel_x: wheel positions along the train [m], leading wheel at 0, others negative, (n_w,).
    wheel_mass: wheelset masses [kg], (n_w,).
    static_loads: static wheel-rail contact forces [N] on rigid supports, (n_w,).
    static_displacement: vehicle DOFs at static equilibrium on rigid supports [m, rad], (n,).
    vehicle_of_wheel: index of the vehicle each wheel belongs to, (n_w,).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    force: np.ndarray
    dof_labels: tuple[str, ...]
    wheel_dofs: np.ndarray
    wheel_x: np.ndarray
    wheel_mass: np.ndarray
    static_loads: np.ndarray
    static_displacement: np.ndarray
    vehicle_of_wheel: np.ndarray

    @property
    def n_dof(self) -> int:
        """Number of vehicle degrees of freedom."""
        return self.M.shape[0]

    @property
    def n_wheels(self) -> int:
        """Number of wheelsets (contact points)."""
        return self.wheel_dofs.shape[0]


def _vehicle_dofs(vehicle: Vehicle, prefix: str) -> tuple[list[str], dict[str, tuple[int, int]]]:
    """DOF labels and, per part, (index of z, index of theta or -1), local numbering."""
    labels: list[str] = []
    index: dict[str, tuple[int, int]] = {}
    for b in vehicle.bodies:
        iz = len(labels)
        labels.append(f"{prefix}{b.name}.z")
        ith = -1
        if b.pitch_inertia > 0:
            ith = len(labels)
            labels.append(f"{prefix}{b.name}.theta")
        index[b.name] = (iz, ith)
    for w in vehicle.wheelsets:
        index[w.name] = (len(labels), -1)
        labels.append(f"{prefix}{w.name}.z")
    return labels, index


def _point_row(n: int, part_index: tuple[int, int], offset: float) -> np.ndarray:
    """Row vector giving the downward displacement of a point ``offset`` m ahead of a centre."""
    row = np.zeros(n)
    iz, ith = part_index
    row[iz] = 1.0
    if ith >= 0:
        row[ith] = offset
    return row


def _assemble_one(vehicle: Vehicle, g: float) -> tuple[np.ndarray, ...]:
    labels, index = _vehicle_dofs(vehicle, "")
    n = len(labels)
    centre = {b.name: b.x for b in vehicle.bodies} | {w.name: w.x for w in vehicle.wheelsets}
    M = np.zeros((n, n))
    f = np.zeros(n)
    for b in vehicle.bodies:
        iz, ith = index[b.name]
        M[iz, iz] = b.mass
        f[iz] += b.mass * g
        if ith >= 0:
            M[ith, ith] = b.pitch_inertia
    for w in vehicle.wheelsets:
        iz, _ = index[w.name]
        M[iz, iz] = w.mass
        f[iz] += w.mass * g
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for s in vehicle.suspensions:
        v = (_point_row(n, index[s.upper], s.x - centre[s.upper])
             - _point_row(n, index[s.lower], s.x - centre[s.lower]))
        K += s.k * np.outer(v, v)
        C += s.c * np.outer(v, v)
    for p in vehicle.preloads:
        f += p.force * _point_row(n, index[p.body], p.x - centre[p.body])
    wheel_dofs = np.array([index[w.name][0] for w in vehicle.wheelsets])
    return M, C, K, f, labels, wheel_dofs


def static_wheel_loads(K: np.ndarray, force: np.ndarray, wheel_dofs: np.ndarray,
                       name: str = "vehicle") -> tuple[np.ndarray, np.ndarray]:
    """Static contact forces [N] and displacements with the wheels held on rigid supports.

    Solves ``K_bb q_b = f_b`` for the free (non-wheel) DOFs, then the support reactions
    ``R = f_w - K_wb q_b`` (compression positive).

    Raises
    ------
    ModelError
        If the bodies are not statically supported (singular ``K_bb``), or a wheel would
        need a tensile support force.
    """
    n = K.shape[0]
    free = np.setdiff1d(np.arange(n), wheel_dofs)
    q = np.zeros(n)
    if free.size:
        K_ff = K[np.ix_(free, free)]
        if np.linalg.matrix_rank(K_ff) < free.size:
            raise ModelError(f"{name}.suspensions", "mechanism",
                             "suspension elements that support every body in bounce and pitch")
        q[free] = np.linalg.solve(K_ff, force[free])
    reactions = force[wheel_dofs] - K[np.ix_(wheel_dofs, free)] @ q[free]
    if np.any(reactions <= 0):
        raise ModelError(f"{name}.static_loads", reactions.tolist(),
                         "compressive (> 0) static wheel loads")
    return reactions, q


def assemble_train(train: Train | Vehicle, g: float = GRAVITY) -> VehicleModel:
    """Assemble the block-diagonal matrices of all vehicles of ``train``.

    Vehicles are not coupled (thesis §7.3). Wheels are numbered front to rear over the whole
    train; the leading wheel is at ``x = 0`` and the others at negative ``x`` [m].
    """
    if isinstance(train, Vehicle):
        train = Train((train,))
    blocks = []
    labels: list[str] = []
    wheel_dofs: list[int] = []
    wheel_x: list[float] = []
    wheel_mass: list[float] = []
    owner: list[int] = []
    offset_dof = 0
    rear_end = 0.0
    for iv, (veh, gap) in enumerate(zip(train.vehicles, train.gaps, strict=True)):
        M, C, K, f, lab, wdofs = _assemble_one(veh, g)
        xs = np.array([w.x for w in veh.wheelsets])
        overhang = 0.5 * (veh.overall_length - veh.wheelbase)
        front_end = 0.0 if iv == 0 else rear_end - gap
        shift = front_end - overhang - xs.max()
        order = np.argsort(-xs, kind="stable")
        for j in order:
            wheel_dofs.append(offset_dof + int(wdofs[j]))
            wheel_x.append(float(xs[j] + shift))
            wheel_mass.append(veh.wheelsets[j].mass)
            owner.append(iv)
        rear_end = xs.min() + shift - overhang
        blocks.append((M, C, K, f))
        labels += [f"{iv}:{s}" for s in lab]
        offset_dof += M.shape[0]
    n = offset_dof
    Mt, Ct, Kt, ft = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    i0 = 0
    for M, C, K, f in blocks:
        sl = slice(i0, i0 + M.shape[0])
        Mt[sl, sl], Ct[sl, sl], Kt[sl, sl], ft[sl] = M, C, K, f
        i0 += M.shape[0]
    wd = np.array(wheel_dofs)
    wx = np.array(wheel_x)
    wx -= wx[0]
    loads, q = static_wheel_loads(Kt, ft, wd, "train")
    return VehicleModel(M=Mt, C=Ct, K=Kt, force=ft, dof_labels=tuple(labels), wheel_dofs=wd,
                        wheel_x=wx, wheel_mass=np.array(wheel_mass),
                        static_loads=loads, static_displacement=q,
                        vehicle_of_wheel=np.array(owner))


# ----------------------------------------------------------------------------------------
# Presets (docs/model.md §4)
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PresetParameter:
    """A named, overridable preset parameter: default value, unit and meaning."""

    value: float
    unit: str
    meaning: str
    allow_zero: bool = False


@dataclass(frozen=True)
class VehiclePreset:
    """A vehicle preset: its source, parameters and builder.

    ``build(**overrides)`` validates the overrides by name and returns a :class:`Vehicle`.
    """

    name: str
    source: str
    parameters: Mapping[str, PresetParameter]
    builder: Callable[..., Vehicle]
    expected_static_load: float | None = None

    def build(self, **overrides: float) -> Vehicle:
        """Build the vehicle with the named parameters replaced by ``overrides``."""
        unknown = sorted(set(overrides) - set(self.parameters))
        if unknown:
            raise ModelError(f"vehicle.{unknown[0]}", overrides[unknown[0]],
                             f"a parameter of preset {self.name!r}: {sorted(self.parameters)}")
        values: dict[str, float] = {}
        for key, spec in self.parameters.items():
            raw = overrides.get(key, spec.value)
            values[key] = check_plausible(
                f"vehicle.{key}", check_positive(f"vehicle.{key}", raw, spec.unit,
                                                 allow_zero=spec.allow_zero),
                spec.unit, allow_zero=spec.allow_zero)
        veh = self.builder(**values)
        return Vehicle(name=veh.name, bodies=veh.bodies, wheelsets=veh.wheelsets,
                       suspensions=veh.suspensions, preloads=veh.preloads, length=veh.length,
                       c_H=veh.c_H, parameters=tuple(sorted(values.items())))


def _two_dof(name: str, m_b: float, m_w: float, k_b: float, c_b: float,
             static_load: float) -> Vehicle:
    preload = static_load - (m_b + m_w) * GRAVITY
    if preload < 0:
        raise ModelError("vehicle.static_load", static_load,
                         f">= the vehicle weight (m_b + m_w) g = {(m_b + m_w) * GRAVITY:.1f} N")
    return Vehicle(
        name=name,
        bodies=(Body("bogie", m_b),),
        wheelsets=(Wheelset("wheelset", m_w, 0.0),),
        suspensions=(Suspension("bogie", "wheelset", 0.0, k_b, c_b),),
        preloads=(Preload("bogie", preload, 0.0),) if preload > 0 else (),
    )


def _flat_wagon(m_c: float, I_c: float, m_w: float, k_b: float, c_b: float, a: float,
                b: float) -> Vehicle:
    return Vehicle(
        name="flat-wagon",
        bodies=(Body("car", m_c, I_c, 0.0),),
        wheelsets=(Wheelset("front", m_w, a), Wheelset("rear", m_w, -b)),
        suspensions=(Suspension("car", "front", a, k_b, c_b),
                     Suspension("car", "rear", -b, k_b, c_b)),
    )


def _bogie(name: str, m_b: float, I_b: float, m_w: float, k_p: float, c_p: float, a: float,
           preload: float, c_H: float | None) -> Vehicle:
    return Vehicle(
        name=name,
        bodies=(Body("bogie", m_b, I_b, 0.0),),
        wheelsets=(Wheelset("front", m_w, a), Wheelset("rear", m_w, -a)),
        suspensions=(Suspension("bogie", "front", a, k_p, c_p),
                     Suspension("bogie", "rear", -a, k_p, c_p)),
        preloads=(Preload("bogie", preload, 0.0),) if preload > 0 else (),
        c_H=c_H,
    )


def _bobo(name: str, m_c: float, I_c: float, m_b: float, I_b: float, m_w: float, k_s: float,
          c_s: float, k_p: float, c_p: float, l_c: float, a: float, length: float) -> Vehicle:
    bodies = [Body("car", m_c, I_c, 0.0), Body("bogie1", m_b, I_b, l_c),
              Body("bogie2", m_b, I_b, -l_c)]
    wheelsets = [Wheelset("w1", m_w, l_c + a), Wheelset("w2", m_w, l_c - a),
                 Wheelset("w3", m_w, -l_c + a), Wheelset("w4", m_w, -l_c - a)]
    susp = [Suspension("car", "bogie1", l_c, k_s, c_s),
            Suspension("car", "bogie2", -l_c, k_s, c_s),
            Suspension("bogie1", "w1", l_c + a, k_p, c_p),
            Suspension("bogie1", "w2", l_c - a, k_p, c_p),
            Suspension("bogie2", "w3", -l_c + a, k_p, c_p),
            Suspension("bogie2", "w4", -l_c - a, k_p, c_p)]
    return Vehicle(name=name, bodies=tuple(bodies), wheelsets=tuple(wheelsets),
                   suspensions=tuple(susp), length=length)


P = PresetParameter

VEHICLE_PRESETS: dict[str, VehiclePreset] = {
    "loco-2dof": VehiclePreset(
        "loco-2dof", "Hegarty 2007 Table 3.1 (locomotive); static 228 kN, erratum of 22.8 kN",
        {"m_b": P(15000.0, "kg", "bogie mass"), "m_w": P(2700.0, "kg", "wheelset mass"),
         "k_b": P(3.0e7, "N/m", "suspension stiffness"),
         "c_b": P(2.0e3, "N s/m", "suspension damping", True),
         "static_load": P(228.0e3, "N", "static wheelset load (difference to the weight is "
                                        "applied as a preload on the bogie)")},
        lambda **p: _two_dof("loco-2dof", **p), 228.0e3),
    "coach-2dof": VehiclePreset(
        "coach-2dof", "Hegarty 2007 Table 3.1 (coach); static 153 kN, erratum of 15.3 kN",
        {"m_b": P(3000.0, "kg", "bogie mass"), "m_w": P(1700.0, "kg", "wheelset mass"),
         "k_b": P(1.5e7, "N/m", "suspension stiffness"),
         "c_b": P(2.0e3, "N s/m", "suspension damping", True),
         "static_load": P(153.0e3, "N", "static wheelset load")},
        lambda **p: _two_dof("coach-2dof", **p), 153.0e3),
    "flat-wagon": VehiclePreset(
        "flat-wagon", "Hegarty 2007 Table 4.1 (Manchester Benchmark vehicle 2, laden)",
        {"m_c": P(40770.0, "kg", "car body mass"),
         "I_c": P(2.2e5, "kg m^2", "car body pitch inertia"),
         "m_w": P(1925.0, "kg", "wheelset mass (each)"),
         "k_b": P(3.6e6, "N/m", "suspension stiffness per axle"),
         "c_b": P(1.0e5, "N s/m", "suspension damping per axle", True),
         "a": P(2.6, "m", "front axle ahead of the centre of mass"),
         "b": P(2.6, "m", "rear axle behind the centre of mass")},
        _flat_wagon, 218.86e3),
    "bogie-ch5": VehiclePreset(
        "bogie-ch5", "Hegarty 2007 §5.3 (bogie of a locomotive, 250 kN body preload); "
        "k_p, c_p chosen to reproduce its ~10 Hz bounce peak (docs/model.md §4); c_H = 93e9",
        {"m_b": P(15260.0, "kg", "bogie mass"), "I_b": P(13665.0, "kg m^2", "bogie pitch inertia"),
         "m_w": P(2670.0, "kg", "wheelset mass (each)"),
         "k_p": P(3.0e7, "N/m", "primary stiffness per axle"),
         "c_p": P(2.0e3, "N s/m", "primary damping per axle", True),
         "a": P(1.235, "m", "semi axle spacing"),
         "preload": P(250.0e3, "N", "body weight preload on the bogie", True)},
        lambda **p: _bogie("bogie-ch5", **p, c_H=93.0e9), 226.043e3),
    "bogie-ch6": VehiclePreset(
        "bogie-ch6", "Hegarty 2007 §6.2.3 (axle spacing 3.0 m, wheel radius 0.40 m)",
        {"m_b": P(3000.0, "kg", "bogie mass"), "I_b": P(2900.0, "kg m^2", "bogie pitch inertia"),
         "m_w": P(950.0, "kg", "wheelset mass (each)"),
         "k_p": P(1.5e7, "N/m", "primary stiffness per axle"),
         "c_p": P(3.2e3, "N s/m", "primary damping per axle", True),
         "a": P(1.5, "m", "semi axle spacing"),
         "preload": P(250.0e3, "N", "body weight preload on the bogie", True)},
        lambda **p: _bogie("bogie-ch6", **p, c_H=None), 149.0345e3),
    "class-181": VehiclePreset(
        "class-181", "Hegarty 2007 App. C.1 (class 181 BoBo locomotive, 10 DOF)",
        {"m_c": P(40.0e3, "kg", "body mass"), "I_c": P(1255.159e3, "kg m^2", "body pitch inertia"),
         "m_b": P(8.477e3, "kg", "bogie mass"), "I_b": P(13.665e3, "kg m^2", "bogie pitch inertia"),
         "m_w": P(2.0e3, "kg", "wheelset mass"),
         "k_s": P(500.0e3, "N/m", "secondary stiffness per bogie"),
         "c_s": P(100.0e3, "N s/m", "secondary damping per bogie", True),
         "k_p": P(1600.0e3, "N/m", "primary stiffness per axle"),
         "c_p": P(200.0e3, "N s/m", "primary damping per axle", True),
         "l_c": P(3.429, "m", "semi distance between bogie centres"),
         "a": P(1.235, "m", "semi axle spacing"),
         "length": P(13.424, "m", "overall length")},
        lambda **p: _bobo("class-181", **p), 159.3e3),
    "mark3-coach": VehiclePreset(
        "mark3-coach", "Hegarty 2007 App. C.2 (Mark 3 coach; bogie centres 13.4 m apart per "
        "docs/model.md §4)",
        {"m_c": P(33.992e3, "kg", "body mass"), "I_c": P(2086.0e3, "kg m^2", "body pitch inertia"),
         "m_b": P(3.0e3, "kg", "bogie mass"), "I_b": P(3.47e3, "kg m^2", "bogie pitch inertia"),
         "m_w": P(2.0e3, "kg", "wheelset mass"),
         "k_s": P(1000.0e3, "N/m", "secondary stiffness per bogie"),
         "c_s": P(100.0e3, "N s/m", "secondary damping per bogie", True),
         "k_p": P(550.0e3, "N/m", "primary stiffness per axle"),
         "c_p": P(200.0e3, "N s/m", "primary damping per axle", True),
         "l_c": P(6.7, "m", "semi distance between bogie centres"),
         "a": P(1.3, "m", "semi axle spacing"),
         "length": P(23.0, "m", "overall length")},
        lambda **p: _bobo("mark3-coach", **p), (33.992e3 + 6.0e3 + 8.0e3) * GRAVITY / 4),
}
del P


def vehicle_preset(name: str, **overrides: float) -> Vehicle:
    """Build preset ``name`` (docs/model.md §4) with parameter ``overrides``.

    Raises
    ------
    ModelError
        For an unknown preset or parameter, or a value out of range.
    """
    if name not in VEHICLE_PRESETS:
        raise ModelError("vehicle.preset", name, f"one of {sorted(VEHICLE_PRESETS)}")
    return VEHICLE_PRESETS[name].build(**overrides)
