"""Which sweep figures a report draws, and their series (docs/campaign.md, "report").

One figure per **study variable**: a numeric swept key that takes two or more values. The
keys that only steer the numerics or the bookkeeping (:func:`is_bookkeeping`: ``ensemble.*``,
``record.*``, ``run.distance``, ``run.warmup``, ``run.dt``, ``run.integrator``,
``irregularity.terms``, ``irregularity.generator``) are study variables only when the
campaign sweeps no physical key (a convergence study).

In the figure of key X, the cases that sweep X are grouped by their values of every other
swept key; each group is one series (a line through its X values, with its 95 % CI band and
its prediction), labelled by the other keys that vary. With few series each wheel gets its
own line; with more (groups x wheels > :data:`MAX_WHEEL_LINES`) each group shows the wheel
with the largest σ_P at each point (the y axis says "largest over wheels"), so a figure
never holds more lines than groups.
"""

from __future__ import annotations

import math
import re
import textwrap
from dataclasses import dataclass, field
from typing import Any

import numpy as np

BOOKKEEPING_PREFIXES = ("ensemble.", "record.")
BOOKKEEPING_KEYS = frozenset({"run.distance", "run.warmup", "run.dt", "run.integrator",
                              "irregularity.terms", "irregularity.generator"})
MAX_WHEEL_LINES = 6
"""Most lines a figure draws one per wheel (groups x wheels); above it, one per group."""
TITLE_WIDTH = 64
"""Characters per title line (the title is wrapped to fit the figure's width)."""

SWEEP_UNITS = {"run.speed": "m/s", "run.distance": "m", "run.warmup": "m", "run.dt": "s",
               "contact.c_H": "N/m^1.5", "irregularity.track_class": "-",
               "vehicle.k_b": "N/m", "vehicle.c_b": "N s/m", "vehicle.m_b": "kg",
               "vehicle.m_w": "kg", "vehicle.m_c": "kg", "vehicle.static_load": "N",
               "vehicle.preload": "N", "track.k_g": "N/m", "track.c_g": "N s/m",
               "track.m_g": "kg", "track.kappa": "N/m^2", "track.gamma": "N s/m^2",
               "track.span": "m", "track.k_ballast": "N/m", "track.k_pad": "N/m",
               "track.bay": "m", "defect.length": "m", "defect.depth": "m",
               "defect.slope": "rad", "defect.half_length": "m"}
"""Axis units of common swept keys (others are labelled by the key alone)."""


def is_bookkeeping(key: str) -> bool:
    """Whether a swept key steers only numerics or bookkeeping, not the physics."""
    return key.startswith(BOOKKEEPING_PREFIXES) or key in BOOKKEEPING_KEYS


def numeric(value: Any) -> bool:
    """A number that can be an x value (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def axis_label(key: str) -> str:
    """``key [unit]`` for the keys with a known unit."""
    return f"{key} [{SWEEP_UNITS[key]}]" if key in SWEEP_UNITS else key


def study_keys(sweeps: list[dict[str, Any]]) -> list[str]:
    """The swept keys that get a figure, in campaign order: numeric keys with two or more
    values over the cases, the bookkeeping ones only if no physical key is swept."""
    keys = list(dict.fromkeys(k for sw in sweeps for k in sw))
    varying = [k for k in keys
               if len({float(sw[k]) for sw in sweeps if numeric(sw.get(k))}) > 1]
    physical = [k for k in keys if not is_bookkeeping(k)]
    return [k for k in varying if not is_bookkeeping(k)] if physical else varying


def _value_text(key: str, value: Any) -> str:
    name = key.split(".", 1)[-1]
    if key == "irregularity.track_class":
        return f"class {value}"
    if isinstance(value, str):
        return value if key in ("irregularity.psd", "vehicle.preset", "contact.model") \
            else f"{name} {value}"
    unit = SWEEP_UNITS.get(key, "")
    return f"{name} = {value:g}{' ' + unit if unit not in ('', '-') else ''}" \
        if numeric(value) else f"{name} = {value}"


def group_cases(sweeps: list[dict[str, Any]], key: str) -> tuple[list[list[int]], list[str]]:
    """Cases sweeping ``key`` (numeric) grouped by their values of every other swept key:
    ``(groups of case positions, labels)``; a label names the other physical keys that vary
    among those cases (empty when none does), and the bookkeeping keys too only where two
    labels would otherwise be the same."""
    sel = [i for i, sw in enumerate(sweeps) if numeric(sw.get(key))]
    others = list(dict.fromkeys(k for i in sel for k in sweeps[i] if k != key))
    shown = [k for k in others if len({repr(sweeps[i].get(k)) for i in sel}) > 1]
    groups: dict[tuple, list[int]] = {}
    for i in sel:
        groups.setdefault(tuple(repr(sweeps[i].get(k)) for k in others), []).append(i)
    def labelled(keys: list[str]) -> list[str]:
        return [", ".join(_value_text(k, sweeps[g[0]][k]) for k in keys if k in sweeps[g[0]])
                for g in groups.values()]

    # the physical keys name a series; the bookkeeping ones (run.distance, run.warmup,
    # ensemble.size, ...) only where the physical ones leave two series alike
    labels = labelled([k for k in shown if not is_bookkeeping(k)])
    if len(set(labels)) < len(labels):
        labels = labelled(shown)
    return list(groups.values()), labels


@dataclass
class Series:
    """One line of a σ_P sweep figure: x values and (n,) σ_P [N] estimate, 95 % CI and
    prediction (NaN where none)."""

    label: str
    x: np.ndarray
    estimate: np.ndarray
    low: np.ndarray
    high: np.ndarray
    predicted: np.ndarray


@dataclass
class SweepFigure:
    """A σ_P figure: its file name, title (wrapped lines), x-axis label and series."""

    key: str
    name: str
    title: str
    xlabel: str
    series: list[Series] = field(default_factory=list)
    ylabel: str = "σ_P [N]"


def slug(key: str) -> str:
    """A file-name-safe form of a key (``run.speed`` -> ``run_speed``)."""
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_")


def sigma_figures(campaign_name: str, cases: list[dict]) -> list[SweepFigure]:
    """The σ_P figures of a run's cases (``cases``: the ``cases[]`` of a run's JSON)."""
    sweeps = [c["sweep"] for c in cases]
    made = []
    for key in study_keys(sweeps):
        groups, labels = group_cases(sweeps, key)
        if not any(len({float(sweeps[i][key]) for i in g}) > 1 for g in groups):
            continue
        n_w = min(len(cases[i]["wheels"]) for g in groups for i in g)
        per_wheel = len(groups) * n_w <= MAX_WHEEL_LINES
        series = []
        for members, label in zip(groups, labels, strict=True):
            members = sorted(members, key=lambda i: float(sweeps[i][key]))
            x = np.array([float(sweeps[i][key]) for i in members])
            table = np.array([[[w["std"]["estimate"], *w["std"]["ci95"],
                                w.get("predicted", {}).get("std", math.nan)]
                               for w in cases[i]["wheels"][:n_w]] for i in members],
                             dtype=float)  # (n, n_w, 4)
            if per_wheel:
                for j in range(n_w):
                    name = ", ".join(p for p in (label, f"wheel {j}" if n_w > 1 else "") if p)
                    series.append(Series(name or "σ_P", x, *table[:, j, :].T))
            else:
                worst = np.nanargmax(np.nan_to_num(table[:, :, 0], nan=-np.inf), axis=1)
                rows = table[np.arange(len(members)), worst, :]
                series.append(Series(label or "σ_P", x, *rows.T))
        others = [k for k in dict.fromkeys(k for sw in sweeps if key in sw for k in sw)
                  if k != key and len({repr(sw.get(k)) for sw in sweeps if key in sw}) > 1]
        title = f"{campaign_name}: σ_P vs {key}" + (
            f"; one line per {', '.join(k.split('.', 1)[-1] for k in others)}" if others else "")
        made.append(SweepFigure(key, f"sweep_{slug(key)}.png",
                                "\n".join(textwrap.wrap(title, TITLE_WIDTH)),
                                axis_label(key), series,
                                "σ_P [N]" if per_wheel else "σ_P [N], largest over wheels"))
    return made
