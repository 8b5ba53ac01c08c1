"""The Python API: what the ``taichi-rail`` command line calls (docs/api.md).

>>> import ensembles as tr
>>> campaign = tr.load_campaign("ensembles/campaigns/quickstart.toml")  # or TOML text, or a dict
>>> pred = tr.predict(campaign)                    # xarray.Dataset (case, wheel)
>>> res = tr.run(campaign, size=64)                # xarray.Dataset (case, wheel), same numbers
>>> res["std_estimate"].sel(wheel=0)               # as `taichi-rail run --json` [N]
>>> raw = tr.open_store(res.attrs["store"])        # every realisation (xarray over the store)
>>> tr.report(res.attrs["store"], "report")        # report.md and the figures

The functions returning datasets are thin: :func:`predict_result` and :func:`run_result`
give the JSON result of ``predict --json`` / ``run --json`` (a ``dict``, docs/campaign.md)
and :func:`result_dataset` turns such a result into an ``xarray.Dataset`` without changing
a number. Units are SI (forces in N, speeds in m/s, times in s), as in the JSON.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taichi_rail.errors import ModelError

from .spec import Campaign
from .spec import load_campaign as _parse_campaign

if TYPE_CHECKING:
    import xarray as xr

    from .progress import Progress

CampaignLike = Campaign | str | os.PathLike | Mapping[str, Any]
"""A parsed campaign, a campaign file's path, a campaign's TOML text or a mapping of its
sections (the TOML file's content as a dict)."""

UNITS = {"static": "N", "std": "N", "max": "N", "min": "N", "predicted_std": "N",
         "predicted_m0": "N^2", "predicted_m2": "N^2 (rad/m)^2",
         "predicted_m4": "N^2 (rad/m)^4", "predicted_zero_crossings_per_m": "1/m",
         "predicted_peaks_per_m": "1/m", "upcrossings_per_m": "1/m", "dt": "s",
         "timing": "s", "std_z": "1", "std_random_z": "1", "sleeper_passing_rms": "N",
         "predicted_sigma_P_random": "N", "predicted_sleeper_passing": "N",
         "predicted_sleeper_passing_frequency": "Hz", "output_contact_force_peak": "N"}
"""Units of the dataset variables by name prefix (the longest matching prefix applies)."""


def load_campaign(source: CampaignLike) -> Campaign:
    """Parse and validate a campaign.

    Parameters
    ----------
    source: a :class:`~ensembles.spec.Campaign` (returned as it is); a path
        (``pathlib.Path``, or a ``str`` naming an existing file) of a campaign TOML file;
        the TOML text itself; or a mapping of its sections, e.g.
        ``{"campaign": {"name": "demo"}, "vehicle": {"preset": "flat-wagon"}, ...,
        "sweep": {"run.speed": [20.0, 40.0]}}`` (written as TOML text and parsed like a file,
        so it gives the same campaign as the file of the same content).

    Raises
    ------
    CampaignError
        (a ``ValueError``) naming the first bad key, its value and what is allowed.
    """
    if isinstance(source, Campaign):
        return source
    if isinstance(source, Mapping):
        from .toml_text import to_toml

        return _parse_campaign(to_toml(source))
    if isinstance(source, os.PathLike):
        return _parse_campaign(Path(source))
    if isinstance(source, str):
        if "\n" not in source and (source.endswith(".toml") or Path(source).is_file()):
            return _parse_campaign(Path(source))
        return _parse_campaign(source)
    raise ModelError("campaign", type(source).__name__,
                     "a campaign file's path, its TOML text or a dict of its sections")


def predict_result(campaign: CampaignLike, figures: str | os.PathLike | None = None, *,
                   allow_large: bool = False, progress: bool = False) -> dict:
    """The ``taichi-rail predict --json`` result of ``campaign`` (docs/campaign.md): per case
    ``index``, ``sweep`` and per wheel ``static`` [N] and ``predicted`` (the linearised-Hertz
    frequency-domain statistics); with ``figures``, FRF, PSD and sweep PNGs are written
    into that folder and listed under ``figures``. ``allow_large``: predict a train beyond
    the vehicle-DOF budget (docs/campaign.md, "Ranges and the resource budget");
    ``progress``: a bar of the cases on stderr."""
    from .prediction import predict_campaign

    return predict_campaign(load_campaign(campaign),
                            Path(figures) if figures is not None else None,
                            allow_large=allow_large, progress=bool(checked_progress(progress)))


def predict(campaign: CampaignLike, figures: str | os.PathLike | None = None) -> xr.Dataset:
    """Frequency-domain prediction of every case, as a dataset over ``(case, wheel)``:
    ``static`` [N], ``predicted_std`` (σ_P) [N], ``predicted_m0``, ``_m2``, ``_m4``,
    ``predicted_zero_crossings_per_m``, ``predicted_peaks_per_m`` [1/m],
    ``predicted_bandwidth`` [-] (and ``predicted_p_first_peak_exceeds`` with ``[analysis]
    exceedance``); NaN where a case has no prediction (a smooth track, a track without a
    frequency-domain model). The swept values are coordinates of ``case``. The numbers are
    those of :func:`predict_result` (``taichi-rail predict --json``)."""
    return result_dataset(predict_result(campaign, figures))


def checked_size(size: Any, key: str = "size") -> int | None:
    """``size`` as an ``int`` (any integer type, numpy's too) in ``ensemble.size``'s range,
    or ``None``; else a :class:`ModelError` naming ``key``."""
    import numbers

    from .spec import RANGES

    if size is None:
        return None
    lo, hi, _ = RANGES["ensemble.size"]
    if isinstance(size, bool) or not isinstance(size, numbers.Integral) or not lo <= size <= hi:
        raise ModelError(key, size, f"an integer in [{lo}, {hi}] (realisations per case, the "
                         "range of ensemble.size)")
    return int(size)


def checked_threads(threads: Any, key: str = "threads") -> int | None:
    """``threads`` as an ``int`` in [1, 4 x the cores here], or ``None``; else a
    :class:`ModelError` naming ``key`` (10000 threads were accepted)."""
    import numbers

    if threads is None:
        return None
    cores = os.cpu_count() or 1
    if (isinstance(threads, bool) or not isinstance(threads, numbers.Integral)
            or not 1 <= threads <= 4 * cores):
        raise ModelError(key, threads,
                         f"an integer in [1, {4 * cores}] (4 x the {cores} cores here)")
    return int(threads)


def checked_progress(progress: Any) -> Any:
    """``progress`` if it is ``None``, a bool or a callable (:class:`Progress`); else a
    :class:`ModelError` (``"yes"`` was silently taken as no progress)."""
    if progress is None or isinstance(progress, bool) or callable(progress):
        return progress
    raise ModelError("progress", progress, "True, False, None or a callable "
                     "progress(case_index, done, total)")


def run_result(campaign: CampaignLike, out: str | os.PathLike | None = None,
               size: int | None = None, *, arch: str = "auto", threads: int | None = None,
               resume: bool = False, scheduler: str | None = None, allow_large: bool = False,
               progress: bool | Progress | None = None, precision: str | None = None) -> dict:
    """The ``taichi-rail run --json`` result of a Monte Carlo run (docs/campaign.md).

    Parameters
    ----------
    campaign: anything :func:`load_campaign` takes.
    out: the result store (a Zarr folder); ``None``: a new store in a fresh temporary
        folder (notebooks: no name clashes between runs; the path is in the result's
        ``store``). Use a path of your own to keep it, or to ``resume`` it.
    size: realisations per case, overriding ``ensemble.size``.
    arch: ``"auto"``, ``"cpu"``, ``"cuda"`` or ``"vulkan"`` (:func:`taichi_rail.backend.init`);
        threads: CPU threads (``None``: all cores).
    resume: continue an existing store of the same campaign (finished chunks are kept).
    scheduler: a ``dask.distributed`` scheduler address to run the chunks on (docs/cluster.md).
    allow_large: run beyond the resource budget that is otherwise refused with an estimate.
    progress: ``True`` for progress bars on stderr, or a callback
        ``progress(case_index, done, total)`` in realisation-steps.
    precision: ``"f64"`` or ``"f32"``: the campaign's ``run.precision`` for every case
        (refused where f32 is not offered, docs/campaign.md); ``None``: the campaign's own.
        The kernels of a process run in one precision: a second run in the other needs a
        new process (:func:`taichi_rail.backend.init`).
    """
    from .runner import run_campaign
    from .toml_text import with_precision

    size = checked_size(size)
    threads = checked_threads(threads)
    progress = checked_progress(progress)
    parsed = with_precision(load_campaign(campaign), precision)
    if out is None:
        folder = tempfile.mkdtemp(prefix="taichi-rail-")
        from .store import default_store_name

        out = Path(folder) / default_store_name(parsed.name)
    return run_campaign(parsed, out=out, arch=arch, threads=threads, size=size,
                        progress=progress, resume=resume, scheduler=scheduler,
                        allow_large=allow_large)


def run(campaign: CampaignLike, out: str | os.PathLike | None = None, size: int | None = None,
        *, arch: str = "auto", threads: int | None = None, resume: bool = False,
        scheduler: str | None = None, allow_large: bool = False,
        progress: bool | Progress | None = None, precision: str | None = None) -> xr.Dataset:
    """Monte Carlo run of every case (arguments as :func:`run_result`), as a dataset over
    ``(case, wheel)`` with the numbers of ``taichi-rail run --json``, named by their JSON
    path: ``std_estimate`` (pooled σ_P) with ``std_ci95_low`` / ``std_ci95_high`` [N],
    ``max_mean``, ``max_q05`` ... ``max_max`` and ``min_*`` (distribution over realisations
    of each realisation's extreme force) [N], ``loss_of_contact_fraction`` [-],
    ``upcrossings_per_m`` [1/m], ``predicted_*`` where a prediction exists, ``std_z``
    (= (σ_MC − σ_pred) / its standard error, as the run's table), and per case
    ``realisations``, ``unstable``, ``dt`` [s], ``timing_*`` [s] and ``output_<name>_<stat>``
    (e.g. ``output_impact_factor_mean``). ``attrs["store"]`` is the store's path:
    :func:`open_store` opens every realisation, :func:`report` writes the report;
    ``attrs["precision"]`` the kernels' float precision."""
    return result_dataset(run_result(campaign, out, size, arch=arch, threads=threads,
                                     resume=resume, scheduler=scheduler,
                                     allow_large=allow_large, progress=progress,
                                     precision=precision))


def open_store(path: str | os.PathLike) -> xr.Dataset:
    """A result store as a lazy ``xarray.Dataset``: one entry per realisation and wheel of
    every measured statistic, the sweep values as coordinates of ``case``, provenance in
    ``attrs`` (docs/campaign.md, "Result store")."""
    from .store import check_structure
    from .store import open_store as _open

    _check_store(path)
    check_structure(path)
    return _open(path)


def report(store: str | os.PathLike, out: str | os.PathLike | None = None, *,
           unverified: bool = False) -> Path:
    """Write ``report.md`` and its PNG figures for a result store into ``out`` (default:
    ``STORE_report`` beside the store); returns the path of ``report.md``. A store without
    integrity digests is refused unless ``unverified`` (then reported, marked so:
    docs/campaign.md, "Result store")."""
    from .reporting import write_report

    path = _check_store(store)
    folder = Path(out) if out is not None else path.with_name(
        path.name.removesuffix(".zarr") + "_report")
    return write_report(path, folder, unverified=unverified)


def _check_store(store: str | os.PathLike) -> Path:
    path = Path(store)
    if not (path / "zarr.json").is_file():
        raise ModelError("STORE", str(store), "an existing result store written by `run`")
    return path


def result_dataset(result: Mapping[str, Any]) -> xr.Dataset:
    """An ``xarray.Dataset`` of a ``predict --json`` or ``run --json`` result, every number
    unchanged: per-wheel entries become variables over ``(case, wheel)`` named by their JSON
    path joined with ``_`` (``std.ci95`` as ``std_ci95_low`` / ``_high``), per-case numbers
    variables over ``case`` (``outputs`` as ``output_<name>_<stat>``), the swept values
    coordinates of ``case`` (named by their key, e.g. ``run.speed``); NaN where a case has
    no such number (e.g. no prediction, fewer wheels). ``attrs``: ``campaign`` and, for a
    run, ``store``."""
    import numpy as np
    import xarray as xr

    cases = list(result.get("cases", []))
    n_c = len(cases)
    n_w = max((len(c.get("wheels", [])) for c in cases), default=0)
    per_wheel: dict[str, np.ndarray] = {}
    per_case: dict[str, np.ndarray] = {}
    for i, case in enumerate(cases):
        for w in case.get("wheels", []):
            j = int(w["wheel"])
            for name, value in _leaves(w, skip=("wheel",)):
                per_wheel.setdefault(name, np.full((n_c, n_w), math.nan))[i, j] = value
        scalars = {k: v for k, v in case.items() if k not in ("index", "sweep", "wheels")}
        for name, value in _leaves(scalars):
            name = name.replace("outputs_", "output_", 1) if name.startswith("outputs_") \
                else name
            per_case.setdefault(name, np.full(n_c, math.nan))[i] = value
    for name in ("realisations", "unstable"):
        if name in per_case and np.isfinite(per_case[name]).all():
            per_case[name] = per_case[name].astype(np.int64)
    for part, predicted in (("std", "predicted_std"),
                            ("std_random", "predicted_sigma_P_random")):
        if f"{part}_estimate" in per_wheel and predicted in per_wheel:
            est, pred = per_wheel[f"{part}_estimate"], per_wheel[predicted]
            half = (per_wheel[f"{part}_ci95_high"] - per_wheel[f"{part}_ci95_low"]) / (2 * 1.96)
            with np.errstate(divide="ignore", invalid="ignore"):
                per_wheel[f"{part}_z"] = np.where(half > 0, (est - pred) / half, math.nan)
    data = {k: (("case", "wheel"), v, _attrs(k)) for k, v in per_wheel.items()}
    data.update({k: (("case",), v, _attrs(k)) for k, v in per_case.items()})
    coords: dict[str, Any] = {"case": np.array([int(c["index"]) for c in cases], dtype=np.int64),
                              "wheel": np.arange(n_w, dtype=np.int64)}
    keys = list(dict.fromkeys(k for c in cases for k in c.get("sweep", {})))
    for key in keys:
        values = [c.get("sweep", {}).get(key) for c in cases]
        numeric = all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                      for v in values)
        coords[key] = ("case", np.array([math.nan if v is None else float(v) for v in values])
                       if numeric else np.array([repr(v) if not isinstance(v, str) else v
                                                 for v in values], dtype=object))
    attrs = {"campaign": str(result.get("campaign", ""))}
    for key in ("store", "device", "precision"):
        if key in result:
            attrs[key] = str(result[key])
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _leaves(entry: Mapping[str, Any], prefix: str = "", skip: tuple[str, ...] = ()):
    """``(name, float)`` for every number in a JSON entry, nested keys joined with ``_``;
    a ``ci95`` pair gives ``_low`` and ``_high``; ``None`` gives NaN; other lists (a
    prediction's ``sleeper_passing_harmonics``) are left to the JSON result."""
    for key, value in entry.items():
        if key in skip:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from _leaves(value, f"{name}_")
        elif isinstance(value, (list, tuple)):
            if key == "ci95":  # other lists (e.g. the harmonics' amplitudes) stay in the JSON
                for s, v in zip(("low", "high"), value, strict=True):
                    yield f"{name}_{s}", math.nan if v is None else float(v)
        elif isinstance(value, bool):
            yield name, float(value)
        elif isinstance(value, (int, float)):
            yield name, float(value)
        elif value is None:
            yield name, math.nan


def _attrs(name: str) -> dict[str, str]:
    from .store import OUTPUT_UNITS

    units = dict(UNITS, **{f"output_{k}": v for k, v in OUTPUT_UNITS.items()})
    matches = [p for p in units if name == p or name.startswith(p + "_")]
    return {"units": units[max(matches, key=len)]} if matches else {}
