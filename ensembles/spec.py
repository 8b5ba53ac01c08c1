"""Campaign files (docs/campaign.md): parsing, validation and expansion into cases.

A campaign is a TOML file; every key is checked against the schema below (unknown keys,
wrong types and out-of-range values raise :class:`CampaignError` naming the key, the value
and what is allowed). ``[sweep]`` is a cartesian product over dotted keys; it may also be
given as an array of tables ``[[sweep]]``, whose products are concatenated (one-at-a-time
parameter studies such as thesis Table 3.3 in one file). Each case is a fully validated
:class:`~ensembles.case.Case` holding the :class:`~taichi_rail.System` that both domains
use; this module only parses (one function per campaign section).
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from taichi_rail.contact import CONTACT_MODELS, DEFAULT_C_H, HertzContact
from taichi_rail.defects import DippedJoint, HungSleepers, WheelFlat
from taichi_rail.errors import ModelError
from taichi_rail.excitation import CLASSED_PSDS, PSD_NAMES, TrackPSD, make_psd
from taichi_rail.files import read_regular
from taichi_rail.integrators import INTEGRATORS as INTEGRATOR_CLASSES
from taichi_rail.precision import PRECISIONS, check_precision, f32_refusal
from taichi_rail.system import System, wheel_positions
from taichi_rail.tracks import TRACK_MODELS, TrackModel, make_track, track_class
from taichi_rail.vehicles import (
    MOVING_FORCE_LISTS,
    MOVING_FORCE_PARAMETERS,
    TRAIN_GAP_MAX,
    VEHICLE_PRESETS,
    MovingForces,
    Train,
    vehicle_preset,
)

from .case import (
    PHASE_MODES,
    Case,
    Defects,
    EnsembleSettings,
    FlatSpec,
    Irregularity,
    JointSpec,
    MeasuredSpec,
    RecordSettings,
    RunSettings,
)

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


class CampaignError(ModelError):
    """A campaign file is invalid; the message names the key, the value and what is allowed."""


NUMBER = (int, float)

SECTIONS: dict[str, dict[str, Any]] = {
    "campaign": {"name": str, "seed": int},
    "contact": {"model": str, "c_H": NUMBER},
    "irregularity": {"psd": str, "track_class": int, "band": list, "generator": str,
                     "terms": int, "file": str, "offset": (str, int, float)},
    "run": {"speed": NUMBER, "distance": NUMBER, "warmup": NUMBER, "integrator": str,
            "dt": (str, int, float), "precision": str},
    "ensemble": {"size": int, "chunk": int},
    "analysis": {"exceedance": dict},
    "record": {"histories": int, "every": int},
}
TOP_LEVEL = set(SECTIONS) | {"vehicle", "train", "track", "defect", "sweep"}
SWEEPABLE = ("vehicle", "track", "contact", "irregularity", "run", "ensemble", "record",
             "defect")
INTEGRATORS = tuple(INTEGRATOR_CLASSES)
"""The integrator names ``run.integrator`` takes besides ``"auto"``."""
DEFECT_KEYS = {"wheel-flat": {"kind": str, "wheel": int, "length": NUMBER, "depth": NUMBER,
                              "radius": NUMBER, "phase": (str, int, float), "shape": str},
               "dipped-joint": {"kind": str, "position": (str, int, float), "slope": NUMBER,
                                "half_length": NUMBER},
               "hung-sleeper": {"kind": str, "sleepers": list, "count": int, "position": str}}
GENERATORS = ("trig", "fft")


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign: ``name``, ``seed``, the TOML ``text`` and its ``cases``;
    ``base``: the absolute folder that relative ``irregularity.file`` paths were read from
    (the campaign file's folder, else the working directory)."""

    name: str
    seed: int
    text: str
    cases: tuple[Case, ...]
    base: str = ""

    @property
    def precision(self) -> str:
        """The kernels' float precision of every case ('f64' | 'f32'; one per campaign:
        :func:`load_campaign` refuses a mix)."""
        return self.cases[0].run.precision if self.cases else PRECISIONS[0]

    def measured_files(self) -> dict[str, str]:
        """Absolute path -> SHA-256 of every measured level file its cases read."""
        return {c.measured.profile.path: c.measured.profile.sha256 for c in self.cases
                if c.measured is not None}


def _type_name(t) -> str:
    if t is NUMBER:
        return "a number"
    if isinstance(t, tuple):
        return " or ".join(_type_name(x) for x in t)
    return {str: "a string", int: "an integer", list: "an array", dict: "an inline table",
            bool: "true or false",
            float: "a number"}[t]


def _check_type(key: str, value: Any, expected) -> None:
    types = expected if isinstance(expected, tuple) else (expected,)
    if bool in types:
        if not isinstance(value, bool):
            raise CampaignError(key, value, _type_name(expected))
        return
    if isinstance(value, bool) or not isinstance(value, types):
        raise CampaignError(key, value, _type_name(expected))


def _check_section(name: str, table: Any, schema: Mapping[str, Any]) -> None:
    if not isinstance(table, dict):
        raise CampaignError(name, table, "a table")
    for key, value in table.items():
        if key not in schema:
            raise CampaignError(f"{name}.{key}", value, f"one of the keys {sorted(schema)}")
        _check_type(f"{name}.{key}", value, schema[key])


CAMPAIGN_MAX_BYTES = 10 * 2**20
"""Largest campaign file read [bytes] (the text is also stored with the results)."""


def _parse_toml(source: str | Path) -> tuple[str, dict]:
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source
                                    and source.endswith(".toml")):
        path = Path(source)
        try:
            data = read_regular(path, CAMPAIGN_MAX_BYTES)  # bounded, and never a FIFO
        except OSError as exc:
            raise CampaignError("campaign file", str(path),
                                f"a readable file ({exc.strerror})") from None
        if len(data) > CAMPAIGN_MAX_BYTES:
            raise CampaignError("campaign file", str(path),
                                f"a TOML file of at most {CAMPAIGN_MAX_BYTES} bytes")
        try:
            text = data.decode("utf-8-sig")  # a leading byte-order mark is allowed
        except UnicodeDecodeError as exc:
            raise CampaignError("campaign file", str(path),
                                f"UTF-8 text (byte {exc.start} is not)") from None
    else:
        text = str(source).removeprefix("\ufeff")
    if "\x00" in text:
        raise CampaignError("campaign file", "a NUL character", "UTF-8 text without NUL")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError("campaign file", "TOML syntax", f"valid TOML ({exc})") from None
    except RecursionError:
        raise CampaignError("campaign file", "nesting too deep",
                            f"TOML whose arrays and tables nest at most {MAX_NESTING} "
                            "levels") from None
    check_nesting(raw)
    return text, raw


MAX_NESTING = 32
"""Deepest nesting of tables and arrays a campaign may have (a valid one nests 4 levels,
e.g. ``sweep`` > key > array > value); a table header ``[a.a.a...]`` nested thousands deep
parses, but every later walk of it (copying a case, printing a value) would recurse past
Python's limit (docs/campaign.md, "Errors")."""


def check_nesting(data: Any, key: str = "campaign file") -> None:
    """Refuse tables and arrays nested deeper than :data:`MAX_NESTING` (a walk without
    recursion, depth first, so a mapping that contains itself is refused too).

    Raises
    ------
    CampaignError
        Naming ``key``.
    """
    stack = [(data, 0)]
    while stack:
        value, depth = stack.pop()
        children = (value.values() if isinstance(value, Mapping)
                    else value if isinstance(value, (list, tuple)) else None)
        if children is None:
            continue
        if depth >= MAX_NESTING:
            raise CampaignError(key, "nesting too deep",
                                f"TOML whose arrays and tables nest at most {MAX_NESTING} "
                                "levels")
        stack.extend((child, depth + 1) for child in children)


def _sweep_tables(raw: Any) -> list[dict[str, list]]:
    tables = raw if isinstance(raw, list) else [raw]
    out = []
    for i, table in enumerate(tables):
        name = "sweep" if not isinstance(raw, list) else f"sweep[{i}]"
        if not isinstance(table, dict):
            raise CampaignError(name, table, "a table of dotted keys to arrays of values")
        for key, values in table.items():
            parts = key.split(".")
            if len(parts) != 2 or parts[0] not in SWEEPABLE:
                raise CampaignError(f"{name}.{key}", values,
                                    "a dotted key section.field with section one of "
                                    + ", ".join(SWEEPABLE))
            if not isinstance(values, list) or not values:
                raise CampaignError(f"{name}.{key}", values, "a non-empty array of values")
        out.append(table)
    return out


def _vehicle_from_table(name: str, table: Any):
    if not isinstance(table, dict):
        raise CampaignError(name, table, "a table with a preset and overrides")
    table = dict(table)
    preset = table.pop("preset", None)
    if preset is None:
        raise CampaignError(f"{name}.preset", None, f"one of {sorted(VEHICLE_PRESETS)}")
    _check_type(f"{name}.preset", preset, str)
    for key in ("gap", "count"):
        if key in table and name == "vehicle":
            raise CampaignError(f"vehicle.{key}", table[key],
                                f"no {key} in [vehicle]: it belongs to a [[train]] entry "
                                "(a vehicle repeated count times, gap [m] to the one ahead)")
        table.pop(key, None)
    if preset not in VEHICLE_PRESETS:
        raise CampaignError(f"{name}.preset", preset, f"one of {sorted(VEHICLE_PRESETS)}")
    params = VEHICLE_PRESETS[preset].parameters
    for key, value in table.items():
        if key not in params:
            raise CampaignError(f"{name}.{key}", value,
                                f"preset, gap, count or a parameter of {preset!r}: "
                                f"{sorted(params)}")
        _check_type(f"{name}.{key}", value, NUMBER)
    try:
        return vehicle_preset(preset, **table)
    except ModelError as exc:
        raise CampaignError(exc.key.replace("vehicle.", f"{name}.", 1), exc.value,
                            exc.allowed) from None


def _moving_forces(table: dict) -> MovingForces:
    values = {k: v for k, v in table.items() if k != "preset"}
    for key, value in values.items():
        if key in MOVING_FORCE_LISTS:
            _force_list(f"vehicle.{key}", value)
            continue
        if key not in MOVING_FORCE_PARAMETERS:
            raise CampaignError(f"vehicle.{key}", value,
                                f"preset or a parameter of 'moving-force': "
                                f"{sorted(MOVING_FORCE_PARAMETERS)} or the arrays "
                                f"{sorted(MOVING_FORCE_LISTS)}")
        _check_type(f"vehicle.{key}", value, int if key == "count" else NUMBER)
    listed = sorted(set(values) & set(MOVING_FORCE_LISTS))
    if listed:
        mixed = sorted(set(values) & set(MOVING_FORCE_PARAMETERS))
        if mixed:
            raise CampaignError(f"vehicle.{mixed[0]}", values[mixed[0]],
                                "no load, count or spacing with positions and loads (one of "
                                "the two ways to give the forces)")
        for key in MOVING_FORCE_LISTS:
            if key not in values:
                other = listed[0]
                raise CampaignError(f"vehicle.{key}", None,
                                    f"an array of {len(values[other])} numbers with "
                                    f"vehicle.{other} ({MOVING_FORCE_LISTS[key][1]} "
                                    f"[{MOVING_FORCE_LISTS[key][0]}])")
        values = {k: tuple(float(x) for x in v) for k, v in values.items()}
    try:
        return MovingForces(**values)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None


FORCE_LIST_MAX = 1000
"""Most forces in an explicit ``positions``/``loads`` list (a 400 m train has about 50)."""


def _force_list(key: str, value: Any) -> None:
    """``vehicle.positions`` / ``vehicle.loads``: a non-empty array of at most
    :data:`FORCE_LIST_MAX` numbers (the values are checked by
    :class:`~taichi_rail.vehicles.MovingForces`)."""
    unit = MOVING_FORCE_LISTS[key.split(".")[1]][0]
    if not isinstance(value, list) or not value or len(value) > FORCE_LIST_MAX:
        raise CampaignError(key, value, f"a non-empty array of at most {FORCE_LIST_MAX} "
                            f"numbers [{unit}]")
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, NUMBER):
            raise CampaignError(f"{key}[{i}]", x, f"a number [{unit}]")


def _train(raw: dict) -> Train | MovingForces:
    if "vehicle" in raw and "train" in raw:
        raise CampaignError("train", "both [vehicle] and [[train]]", "one of the two")
    if "vehicle" in raw:
        table = raw["vehicle"]
        if isinstance(table, dict) and table.get("preset") == MovingForces.name:
            return _moving_forces(table)
        return Train((_vehicle_from_table("vehicle", raw["vehicle"]),))
    if "train" not in raw:
        raise CampaignError("vehicle", None, "a [vehicle] table or a [[train]] array")
    entries = raw["train"]
    if not isinstance(entries, list) or not entries:
        raise CampaignError("train", entries, "an array of tables [[train]]")
    vehicles, gaps = [], []
    for i, entry in enumerate(entries):
        name = f"train[{i}]"
        if not isinstance(entry, dict):
            raise CampaignError(name, entry, "a table")
        count = entry.get("count", 1)
        try:
            _in_range("train.count", count)
        except CampaignError as exc:
            raise CampaignError(f"{name}.count", count, exc.allowed) from None
        gap = entry.get("gap", 0.0)
        _check_type(f"{name}.gap", gap, NUMBER)
        if not (math.isfinite(gap) and 0 <= gap <= TRAIN_GAP_MAX):
            raise CampaignError(f"{name}.gap", gap,
                                f"a number in [0, {TRAIN_GAP_MAX:g}] [m] (the clear distance "
                                "between the vehicles of one train)")
        veh = _vehicle_from_table(name, entry)
        for _ in range(count):
            vehicles.append(veh)
            gaps.append(float(gap) if vehicles[1:] else 0.0)
    return Train(tuple(vehicles), tuple(gaps))


def _track(raw: dict):
    table = raw.get("track", {"model": "rigid"})
    if not isinstance(table, dict):
        raise CampaignError("track", table, "a table with model = ...")
    table = dict(table)
    model = table.pop("model", None)
    if model is None:
        raise CampaignError("track.model", None, f"one of {sorted(TRACK_MODELS)}")
    _check_type("track.model", model, str)
    try:
        params = track_class(model).PARAMETERS
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    for key, value in table.items():
        if key not in params:
            raise CampaignError(f"track.{key}", value,
                                f"model or a parameter of track {model!r}: {sorted(params)}")
        kind = track_class(model).parameter_type(key)
        _check_type(f"track.{key}", value, NUMBER if kind is float
                    else (*NUMBER, str) if kind == (float, str) else kind)
    try:
        return make_track(model, **table)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None


MAX_CASES = 10_000
"""Most cases a campaign may have (each is planned, and predicted, before any runs)."""

RANGES: dict[str, tuple[float, float, str]] = {
    "run.speed": (0.1, 300.0, "m/s"),
    "run.distance": (0.0, 1.0e5, "m"),
    "run.dt": (1.0e-8, 0.1, "s"),
    "contact.c_H": (1.0e9, 1.0e13, "N/m^1.5"),
    "analysis.exceedance.above_static": (0.0, 1.0e7, "N"),
    "analysis.exceedance.distance": (0.0, 1.0e5, "m"),
    "ensemble.size": (1, 10_000_000, ""),
    "ensemble.chunk": (1, 1_000_000, ""),
    "irregularity.terms": (1, 100_000, ""),
    "record.every": (1, 1_000_000, ""),
    "record.histories": (0, 10_000, ""),
    "train.count": (1, 1_000, ""),
}
"""Plausible range ``(lo, hi, unit)`` per key (``lo`` excluded for the floats, included for
the integers): beyond them a number is a typo or a unit slip, and the run would overflow or
exhaust the machine before saying so (docs/campaign.md, "Ranges"). ``run.speed`` above
0.1 m/s (0.36 km/h, a creeping shunt: slower, the response is the static one and the run's
``distance / (speed dt)`` steps exceed any budget)."""


def _in_range(key: str, value: Any) -> Any:
    """``value`` if it lies in :data:`RANGES` ``[key]``, else one clear :class:`CampaignError`."""
    lo, hi, unit = RANGES[key]
    u = f" [{unit}]" if unit else ""
    if isinstance(lo, int) and isinstance(hi, int):
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise CampaignError(key, value, f"an integer in [{lo}, {hi}]{u}")
    elif not (isinstance(value, NUMBER) and not isinstance(value, bool)
              and math.isfinite(value) and lo < value <= hi):
        raise CampaignError(key, value, f"a number in ({lo:g}, {hi:g}]{u}")
    return value


def _positive(key: str, value: Any, unit: str, allow_zero: bool = False) -> float:
    ok = isinstance(value, NUMBER) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise CampaignError(key, value, f"a finite number {bound} [{unit}]")
    return float(value)


def parse_case(index: int, raw: dict, sweep: dict[str, Any], base: Path | None = None) -> Case:
    """The :class:`~ensembles.case.Case` number ``index`` of one campaign table ``raw``
    (its ``sweep`` applied; ``base``: the folder of a relative ``irregularity.file``), each
    section parsed in turn, so the first problem of the file is the one reported.

    Raises
    ------
    CampaignError
        For the first problem found (key, value, what is allowed).
    """
    _check_sections(raw)
    defects = _defects(raw.get("defect", []))
    train = _train(raw)
    track = _track(raw)
    try:  # here too for predict, which plans nothing
        defects.check(train, track)
    except ModelError as exc:
        if isinstance(exc, CampaignError):
            raise
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    contact = _contact(raw, train)
    psd, irregularity, measured_irr = _irregularity(raw)
    speed, run = _run(raw)
    ensemble = _ensemble(raw)
    exceedance = _exceedance(raw)
    record = _record(raw)
    try:
        system = System(train, track, contact, speed)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    run = _resolved(run, track)
    measured = None
    if measured_irr is not None:
        measured = _measured(measured_irr, Path.cwd() if base is None else base, system,
                             run.distance)
        psd = measured.psd
    return Case(index=index, sweep=sweep, system=system, psd=psd, irregularity=irregularity,
                run=run, ensemble=ensemble, exceedance=exceedance, record=record, raw=raw,
                defects=defects, measured=measured)


def _check_sections(raw: dict) -> None:
    """Every top-level section is known, and the keys of the fixed-schema ones
    (:data:`SECTIONS`) have their types."""
    for section in raw:
        if section not in TOP_LEVEL:
            raise CampaignError(section, raw[section], f"one of the sections {sorted(TOP_LEVEL)}")
    for section, schema in SECTIONS.items():
        if section in raw:
            _check_section(section, raw[section], schema)


def _contact(raw: dict, train: Train | MovingForces) -> HertzContact:
    """``[contact]``: the Hertz law (``c_H`` [N/m^1.5] defaults to the first vehicle's)."""
    contact_t = raw.get("contact", {})
    model = contact_t.get("model", "hertz")
    if model not in CONTACT_MODELS:
        raise CampaignError("contact.model", model, f"one of {list(CONTACT_MODELS)}")
    vehicles = train.vehicles if isinstance(train, Train) else ()
    default_cH = next((v.c_H for v in vehicles if v.c_H is not None), DEFAULT_C_H)
    c_H = float(_in_range("contact.c_H", contact_t.get("c_H", default_cH)))
    return HertzContact(c_H=c_H, linear=model == "hertz-linear")


def _irregularity(raw: dict) -> tuple[TrackPSD | None, Irregularity, dict | None]:
    """``[irregularity]``: ``(psd, generator settings, the table of a measured profile or
    None)``; a measured file replaces the keys of a PSD (refused beside it, :func:`_measured`)."""
    irr = raw.get("irregularity", {})
    measured_irr = irr if "file" in irr or "offset" in irr else None
    if measured_irr is not None:
        irr = {}
    psd_name = irr.get("psd", "none")
    if psd_name not in PSD_NAMES:
        raise CampaignError("irregularity.psd", psd_name, f"one of {list(PSD_NAMES)}")
    track_class = irr.get("track_class")
    if track_class is not None and psd_name not in CLASSED_PSDS:
        raise CampaignError("irregularity.track_class", track_class,
                            f"no track_class: {psd_name!r} has no classes")
    band = irr.get("band")
    if band is not None and psd_name == "none":
        raise CampaignError("irregularity.band", band, "no band with psd = 'none' (a smooth "
                            "track has no spectrum to limit)")
    if band is not None and (len(band) != 2 or not all(
            isinstance(b, NUMBER) and not isinstance(b, bool) for b in band)):
        raise CampaignError("irregularity.band", band, "[lo, hi] in rad/m")
    try:
        psd = make_psd(psd_name, track_class, band)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    generator = irr.get("generator", "fft")
    if generator not in GENERATORS:
        raise CampaignError("irregularity.generator", generator, f"one of {list(GENERATORS)}")
    terms = _in_range("irregularity.terms", irr.get("terms", 2000))
    return psd, Irregularity(generator, terms), measured_irr


def _run(raw: dict) -> tuple[float, RunSettings]:
    """``[run]``: ``(speed [m/s], settings)``; ``integrator`` may still be ``"auto"``
    (:func:`_resolved` gives the track's)."""
    run_t = raw.get("run", {})
    if "speed" not in run_t:
        raise CampaignError("run.speed", None, "a finite number > 0 [m/s]")
    speed = float(_in_range("run.speed", run_t["speed"]))
    distance = float(_in_range("run.distance", run_t.get("distance", 1500.0)))
    warmup = _positive("run.warmup", run_t.get("warmup", min(20.0 * speed, 0.5 * distance)),
                       "m", allow_zero=True)
    if warmup >= distance:
        raise CampaignError("run.warmup", warmup, f"< run.distance = {distance:g} m")
    integrator = run_t.get("integrator", "auto")
    if integrator not in INTEGRATORS and integrator != "auto":
        raise CampaignError("run.integrator", integrator,
                            f"'auto' or one of {list(INTEGRATORS)}")
    dt = run_t.get("dt", "auto")
    if isinstance(dt, str):
        if dt != "auto":
            raise CampaignError("run.dt", dt, "'auto' or a time step > 0 [s]")
    else:
        dt = float(_in_range("run.dt", dt))
    try:
        precision = check_precision("run.precision", run_t.get("precision", PRECISIONS[0]))
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    return speed, RunSettings(distance, warmup, integrator, dt, precision)


def _resolved(run: RunSettings, track: TrackModel) -> RunSettings:
    """``run`` with ``integrator = "auto"`` resolved to the track's
    :attr:`~taichi_rail.tracks.base.TrackModel.DEFAULT_INTEGRATOR` (the track says which
    method its cases need), and ``precision = "f32"`` refused where it is not offered."""
    integrator = track.DEFAULT_INTEGRATOR if run.integrator == "auto" else run.integrator
    if run.precision == "f32":
        reason = f32_refusal(track.model, integrator)
        if reason is not None:
            raise CampaignError("run.precision", run.precision,
                                f"'f64' for run.integrator = {integrator!r} on track.model = "
                                f"{track.model!r}: {reason} (docs/architecture.md, "
                                "\"Single precision\")")
    return replace(run, integrator=integrator)


def _ensemble(raw: dict) -> EnsembleSettings:
    """``[ensemble]``: realisations per case and per kernel launch."""
    ens = raw.get("ensemble", {})
    return EnsembleSettings(_in_range("ensemble.size", ens.get("size", 100)),
                            _in_range("ensemble.chunk", ens.get("chunk", 256)))


def _exceedance(raw: dict) -> tuple[float, float] | None:
    """``[analysis] exceedance``: ``(above_static [N], distance [m])`` or ``None``."""
    exc_t = raw.get("analysis", {}).get("exceedance")
    if exc_t is None:
        return None
    allowed = {"above_static", "distance"}
    extra = sorted(set(exc_t) - allowed)
    if extra:
        raise CampaignError(f"analysis.exceedance.{extra[0]}", exc_t[extra[0]],
                            f"one of the keys {sorted(allowed)}")
    missing = sorted(allowed - set(exc_t))
    if missing:
        raise CampaignError(f"analysis.exceedance.{missing[0]}", None, "a number > 0")
    return (float(_in_range("analysis.exceedance.above_static", exc_t["above_static"])),
            float(_in_range("analysis.exceedance.distance", exc_t["distance"])))


def _record(raw: dict) -> RecordSettings:
    """``[record]``: the kept time histories."""
    rec = raw.get("record", {})
    return RecordSettings(_in_range("record.histories", rec.get("histories", 0)),
                          _in_range("record.every", rec.get("every", 10)))


MEASURED_ALONE = ("psd", "track_class", "band", "generator", "terms")
"""``[irregularity]`` keys refused beside ``file`` (they describe a random PSD profile)."""


@functools.lru_cache(maxsize=16)
def _read_measured(path: str, mtime_ns: int, size: int):
    """A level file and its PSD estimate, read once per file version (path, mtime, size)."""
    from analysis.profile_psd import estimate_psd
    from taichi_rail.measured import read_level_file

    profile = read_level_file(path)
    profile.warn_if_not_metres()
    return profile, estimate_psd(profile).estimated_psd()


def _measured(irr: dict, base: Path, system: System, distance: float) -> MeasuredSpec:
    """The ``[irregularity]`` table of a measured profile (docs/campaign.md): ``file``
    (relative to ``base``) and ``offset``; the file must cover ``run.distance`` and the
    vehicle (checked again with the exact travel when the case is planned)."""
    if "file" not in irr:
        raise CampaignError("irregularity.offset", irr["offset"],
                            "no offset without irregularity.file (a measured profile)")
    for key in MEASURED_ALONE:
        if key in irr:
            raise CampaignError(f"irregularity.{key}", irr[key],
                                "no " + key + " with irregularity.file: a measured profile "
                                "replaces psd, track_class, band, generator and terms")
    name = irr["file"]
    if not name:
        raise CampaignError("irregularity.file", name, "the path of a level file")
    path = Path(name) if Path(name).is_absolute() else base / name
    offset = irr.get("offset", "uniform")
    if isinstance(offset, str):
        if offset != "uniform":
            raise CampaignError("irregularity.offset", offset, "'uniform' or a number >= 0 [m]")
    else:
        offset = _positive("irregularity.offset", offset, "m", allow_zero=True)
    try:
        try:
            stat = path.stat()
        except OSError:
            from taichi_rail.measured import read_level_file

            read_level_file(path)  # the one-line error of a missing or unreadable file
            raise
        profile, psd = _read_measured(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        spec = MeasuredSpec(profile, offset, psd)
        spec.check(float(-np.min(wheel_positions(system))), distance)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    return spec


def _defects(entries: Any) -> Defects:
    """Parse the ``[[defect]]`` tables (docs/campaign.md; the model in :mod:`ensembles.case`,
    the rules of their placing in :mod:`ensembles.case_plan`)."""
    if not isinstance(entries, list):
        raise CampaignError("defect", entries, "an array of tables [[defect]]")
    flats, joints, hung = [], [], []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise CampaignError(f"defect[{i}]", entry, "a table with kind = ...")
        kind = entry.get("kind")
        if kind not in DEFECT_KEYS:
            raise CampaignError("defect.kind", kind, f"one of {sorted(DEFECT_KEYS)}")
        schema = DEFECT_KEYS[kind]
        for key, value in entry.items():
            if key not in schema:
                raise CampaignError(f"defect.{key}", value,
                                    f"a key of a {kind!r} defect: {sorted(schema)}")
            _check_type(f"defect.{key}", value, schema[key])
        try:
            if kind == "wheel-flat":
                phase = entry.get("phase", "uniform")
                phase = _mode("defect.phase", phase)
                shape = {k: entry[k] for k in ("wheel", "length", "depth", "radius", "shape")
                         if k in entry}
                flats.append(FlatSpec(WheelFlat(**shape), phase))
            elif kind == "dipped-joint":
                pos = _mode("defect.position", entry.get("position", "uniform"))
                joint = JointSpec(pos, float(entry.get("slope", 0.01)),
                                  float(entry.get("half_length", 0.3)))
                # validates slope and half_length (and a numeric position)
                DippedJoint(pos if isinstance(pos, float) else 0.0, joint.slope,
                            joint.half_length)
                joints.append(joint)
            else:
                if "position" in entry and entry["position"] != "uniform":
                    raise CampaignError("defect.position", entry["position"],
                                        "'uniform' (with count)")
                if "position" in entry and "count" not in entry:
                    raise CampaignError("defect.position", entry["position"],
                                        "only with count (random sleepers)")
                hung.append(HungSleepers(
                    sleepers=tuple(entry["sleepers"]) if "sleepers" in entry else None,
                    count=entry.get("count")))
        except ModelError as exc:
            if isinstance(exc, CampaignError):
                raise
            raise CampaignError(exc.key, exc.value, exc.allowed) from None
    return Defects(tuple(flats), tuple(joints), tuple(hung))


def _mode(key: str, value: Any) -> float | str:
    if isinstance(value, str):
        if value not in PHASE_MODES:
            raise CampaignError(key, value, f"one of {list(PHASE_MODES)} or a number [m]")
        return value
    if isinstance(value, bool) or not math.isfinite(value) or value < 0:
        raise CampaignError(key, value, f"one of {list(PHASE_MODES)} or a number >= 0 [m]")
    return float(value)


def _apply(raw: dict, key: str, value: Any) -> None:
    section, name = key.split(".")
    if section == "defect":
        tables = raw.get("defect")
        if not isinstance(tables, list) or len(tables) != 1:
            raise CampaignError(f"sweep.{key}", value,
                                "a swept defect key needs exactly one [[defect]] table")
        tables[0][name] = value
        return
    if section == "vehicle" and "vehicle" not in raw:
        raise CampaignError(f"sweep.{key}", value, "a swept vehicle key needs a [vehicle] table")
    table = raw.setdefault(section, {})
    if not isinstance(table, dict):
        raise CampaignError(f"sweep.{key}", value, f"a [{section}] table to sweep into")
    table[name] = value


@functools.lru_cache(maxsize=8)
def _campaign_from_text(text: str, base: str | None) -> Campaign:
    return load_campaign(text, base=base)


_FILE_STAMPS: dict[tuple[str, str | None], tuple] = {}


def _files_stamp(campaign: Campaign) -> tuple:
    """``(path, mtime_ns, size)`` of every measured level file the campaign read (``None``
    for one that is gone)."""
    stamp = []
    for path in sorted(campaign.measured_files()):
        try:
            st = os.stat(path)
            stamp.append((path, st.st_mtime_ns, st.st_size))
        except OSError:
            stamp.append((path, None, None))
    return tuple(stamp)


def campaign_from_text(text: str, base: str | None = None) -> Campaign:
    """:func:`load_campaign` of a campaign's TOML text, parsed once per process for the last
    8 texts (a store and each Dask worker read the same stored text for every chunk);
    ``base``: the folder of relative ``irregularity.file`` paths (default: the working
    directory). A measured level file changed on disk since it was parsed (time stamp or
    size) is read again, so a long-lived worker never runs a stale profile and the store's
    SHA-256 check sees the file as it is now."""
    campaign = _campaign_from_text(text, base)
    stamp = _files_stamp(campaign)
    if _FILE_STAMPS.setdefault((text, base), stamp) != stamp:
        _campaign_from_text.cache_clear()
        _FILE_STAMPS.clear()
        campaign = _campaign_from_text(text, base)
        _FILE_STAMPS[(text, base)] = _files_stamp(campaign)
    return campaign


def load_campaign(source: str | Path, base: str | Path | None = None) -> Campaign:
    """Parse and validate a campaign from a file path or TOML text.

    A relative ``irregularity.file`` is read from the campaign file's folder, or for TOML
    text from ``base`` (default: the working directory).

    Raises
    ------
    CampaignError
        For the first problem found (key, value, what is allowed).
    """
    from_file = isinstance(source, Path) or (isinstance(source, str) and "\n" not in source
                                             and source.endswith(".toml"))
    text, raw = _parse_toml(source)
    folder = (Path(source).resolve().parent if from_file
              else Path(base).resolve() if base is not None else Path.cwd())
    camp = raw.get("campaign")
    if camp is None:
        raise CampaignError("campaign.name", None, "a [campaign] table with a name")
    _check_section("campaign", camp, SECTIONS["campaign"])
    name = camp.get("name")
    if not name:
        raise CampaignError("campaign.name", name, "a non-empty string")
    if not name.isprintable():  # it is printed in every table and report, and on figures
        raise CampaignError("campaign.name", name, "a name without control characters "
                            "(line breaks, escape codes, direction overrides)")
    seed = camp.get("seed", 0)
    if seed < 0:
        raise CampaignError("campaign.seed", seed, "an integer >= 0")
    sweeps = _sweep_tables(raw["sweep"]) if "sweep" in raw else [{}]
    n_cases = sum(math.prod(len(v) for v in table.values()) for table in sweeps)
    if n_cases > MAX_CASES:
        raise CampaignError("sweep", f"{n_cases} cases",
                            f"at most {MAX_CASES} cases per campaign (split the study into "
                            "several campaigns)")
    base = {k: v for k, v in raw.items() if k != "sweep"}
    cases: list[Case] = []
    for t, table in enumerate(sweeps):
        keys = list(table)
        for index in itertools.product(*(range(len(table[k])) for k in keys)):
            case_raw = copy.deepcopy(base)
            sweep = {k: table[k][i] for k, i in zip(keys, index, strict=True)}
            try:
                for key, value in sweep.items():
                    _apply(case_raw, key, value)
                cases.append(parse_case(len(cases), case_raw, sweep, folder))
            except CampaignError as exc:
                if not sweep:
                    raise
                table_name = "sweep" if not isinstance(raw["sweep"], list) else f"sweep[{t}]"
                where = ", ".join(f"{table_name}.{k}[{i}] = {table[k][i]!r}"
                                  for k, i in zip(keys, index, strict=True))
                raise CampaignError(exc.key, exc.value, f"{exc.allowed} (in the case of "
                                    f"{where})") from None
    precisions = sorted({c.run.precision for c in cases})
    if len(precisions) > 1:
        raise CampaignError("run.precision", precisions,
                            "one precision for every case of a campaign (a process runs its "
                            "kernels in one: run the other in a campaign of its own)")
    return Campaign(name=name, seed=seed, text=text, cases=tuple(cases), base=str(folder))
