"""The result store (docs/campaign.md, "Result store"): a resumable Zarr (format 3) directory store.

Layout
------
Dimensions ``case``, ``realisation``, ``wheel``, ``history``, ``sample`` (kept time
histories). The sweep values are coordinates of ``case`` (NaN / ``""`` where a case of a
``[[sweep]]`` list lacks the key).
Cases with fewer wheels, realisations or samples than the largest are padded with NaN.

Per case, realisation and wheel: ``std`` [N] RMS of ``P - P_s`` over the recording window;
``mean`` [N] mean of ``P - P_s``; ``max``, ``min`` [N]; ``loss_of_contact_time`` [s];
``upcrossings`` [-] of ``P_s + level``; ``count`` [-] recorded steps; and every other
summary of :func:`taichi_rail.records.per_realisation` under its own name (``rail_max`` [m],
the largest rail displacement under the wheel). Per case and
realisation: ``unstable`` (bool; ``True`` in padding and in chunks not yet run),
``contact_force_peak`` [N] (max over wheels, NaN if unstable) and every per-realisation
output of the track model (docs/campaign.md, "Outputs"). Per case and wheel: ``static`` [N]. Per
case: ``dt`` [s], ``speed`` [m/s], ``steps``, ``size`` (realisations of the case).
``history_force`` (case, history, sample, wheel) [N] at ``history_time`` (case, sample) [s].
Bookkeeping lives in the sub-group ``chunks`` (``xarray.open_zarr(path, group="chunks")``,
outside the result Dataset): ``done`` (case, chunk) uint8 and ``seconds`` (case, chunk,
phase) [s] wall time per timed phase (``phases`` attribute).

Atomicity and resume
--------------------
Every per-realisation array is chunked on disk as one case by :func:`store_chunk`
realisations, the unit the runner computes and writes ("store chunk" ``k`` of case ``c``
holds realisations ``[k Z, (k + 1) Z)``), and ``done`` is chunked one flag per file. A store
chunk is written by :func:`write_chunk`: first its region of every variable (Zarr chunks
that no other store chunk touches), then its timing, then its ``done`` flag, last. Zarr's
``LocalStore`` (zarr >= 3.1.2, zarr-python PR 3412) writes each key to a temporary file and
renames it into place, so a SIGKILL leaves every key either old or new, never torn (a power
cut is another matter: nothing is fsynced). The store itself is created under a temporary
name and renamed into place, so it exists complete or not at all. A process killed anywhere before
the flag is written leaves the flag 0: a resume recomputes that chunk (the results depend
only on ``(seed, case, realisation)``) and overwrites the whole region, so nothing is lost
and nothing is counted twice. Stale ``*.partial`` temporary files of a killed writer are
removed on resume.

Integrity (docs/campaign.md, "Result store": "Integrity", "Unverified stores"). Just before
its flag, a chunk's SHA-256 goes to ``chunks/digest`` (case, chunk, 4 uint64): the chunk's
position (case position, chunk index, realisations), then the name, shape and bytes of its
region of every array listed in the ``chunk_arrays`` attribute (fixed at creation: every
output array is created with the store), read back from the store. The small arrays
(``store_arrays``) and every attribute are covered by ``store_digest`` (:func:`store_digests`),
written at creation and, for the ``runs`` entry a resume adds, in the same metadata write as
that entry; :func:`check_store_digest` names the first item that differs. A store without
``digest_format`` :data:`DIGEST_FORMAT` is unverified (:func:`verified`): ``report`` refuses
it unless asked to report it marked so. Plain digests find accidents and careless edits;
they are no signature. A flag set over data that are not there (a power cut
without fsync, a full disk, a deleted or edited Zarr chunk: it reads back as the fill value,
or fails to decode) no longer passes for a finished chunk: :func:`damaged_chunks` finds it,
``report`` refuses the store naming the chunk (:func:`check_integrity`), and ``--resume``
clears its flag and recomputes it. The stored ``campaign_text`` must match
``campaign_sha256``. Leftover ``.NAME.zarr.creating-*`` folders of a run killed while
creating the store are reported (they hold no results).

Paths. ``--out`` is used literally (:func:`literal`: no ``~`` expansion by a library), and
the default store name is :func:`default_store_name` of the campaign name.

Provenance (attributes): ``package``, ``version``, ``campaign`` (name), ``campaign_text``,
``campaign_sha256``, ``seed``, ``seeds`` (how realisation inputs are drawn), ``chunk`` (Z),
``arch``, ``threads``, ``scheduler`` (of the run that created the store; ``runs`` lists
every run and resume), ``precision`` (the kernels' float precision, ``"f64"`` or ``"f32"``:
the campaign's ``run.precision``; a store without it is f64), ``dt`` and ``integrator``
(JSON lists per case, [s] and names),
``predicted`` (JSON per case index: the frequency-domain prediction or null),
``campaign_dir`` (the folder of relative measured-profile files), ``measured_files``
(JSON: path -> SHA-256 of each ``irregularity.file``; :func:`check_measured_files` refuses a
resume or a report when one changed), and ``chunk_arrays``, ``store_arrays``,
``digest_format``, ``store_digest`` (integrity, above).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import time
import uuid
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

import taichi_rail
from taichi_rail.errors import ModelError

PER_WHEEL = {"std": "rms", "mean": "mean", "max": "max", "min": "min",
             "loss_of_contact_time": "loss_of_contact_time", "upcrossings": "upcrossings",
             "count": "count"}
"""Store variable -> key of :func:`taichi_rail.records.per_realisation`; any other key it
returns (e.g. ``rail_max`` [m]) is stored under its own name (:func:`per_wheel_variables`)."""
UNITS = {"std": "N", "mean": "N", "max": "N", "min": "N", "loss_of_contact_time": "s",
         "upcrossings": "1", "count": "1", "contact_force_peak": "N", "static": "N", "dt": "s",
         "speed": "m/s", "history_force": "N", "history_time": "s", "seconds": "s", "rail_max": "m"}
OUTPUT_UNITS = {"impact_factor": "1", "bridge_deflection_max": "m", "bridge_moment_max": "N m",
                "rail_displacement_max": "m", "rail_moment_max": "N m", "pad_force_max": "N",
                "ballast_force_max": "N", "contact_force_peak": "N", "impact_factor_moment": "1"}
"""Output names and units (docs/campaign.md, "Outputs")."""
PHASES = ("sampling", "integration")
"""Timed phases of a chunk (``chunks.Timer`` names) stored in ``chunks/seconds``."""
DIGEST_WORDS = 4
"""A chunk's SHA-256 is stored as 4 uint64 words in ``chunks/digest``."""
DIGEST_FORMAT = 2
"""``digest_format`` of the stores written now (docs/campaign.md, "Result store",
"Integrity"): 2 = chunk digests bound to their (case, chunk) position and ``store_digest``
over the small arrays and the attributes. A store without the attribute is older: 1 if it
has ``chunks/digest`` (chunk digests not bound to a position, nothing else covered), else
0 (no digests); both are *unverified*."""


class StoreError(ModelError):
    """A store cannot be created or resumed; the message says why and how to fix it."""

    def __init__(self, message: str) -> None:
        ValueError.__init__(self, message)
        self.key, self.value, self.allowed = "--out", None, message


@dataclass(frozen=True)
class CaseLayout:
    """What the store must know about a case before any chunk runs.

    Attributes
    ----------
    index: case index. sweep: swept values by dotted key. size: realisations.
    n_w: wheels. static: P_s [N], (n_w,). dt: time step [s]. speed: c [m/s].
    steps: steps per realisation. histories: kept histories. history_time: (n_hist,) [s].
    integrator: ``"rk4"`` | ``"zhai"`` | ``"newmark"``. predicted: per-wheel ``predicted``
    (docs/campaign.md) mappings or ``None`` (no linear prediction). outputs: names of the
    per-realisation outputs of its track model (docs/campaign.md, "Outputs"), created with
    the store.
    smooth_rms: per wheel the RMS of ``P - P_s`` [N] of the case's smooth twin
    (:mod:`ensembles.sleeper_passing`) or ``None``.
    """

    index: int
    sweep: dict[str, Any]
    size: int
    n_w: int
    static: np.ndarray
    dt: float
    speed: float
    steps: int
    histories: int
    history_time: np.ndarray
    integrator: str
    predicted: list[dict] | None
    outputs: tuple[str, ...] = ()
    smooth_rms: list[float] | None = None


STORE_NAME_MAX = 100
"""Longest default store name (characters before ``.zarr``)."""


def default_store_name(campaign_name: str) -> str:
    """``NAME.zarr`` for a campaign name, made safe as one file name in the working
    directory: every character but letters, digits, ``.``, ``_`` and ``-`` becomes ``_`` (so
    no separator, ``~`` or control character survives), leading dots are dropped (no ``..``
    and no hidden store), at most :data:`STORE_NAME_MAX` characters; ``campaign`` if nothing
    is left."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", campaign_name).lstrip(".")[:STORE_NAME_MAX]
    return f"{stem or 'campaign'}.zarr"


def literal(path: str | Path) -> str:
    """``path`` as an absolute file-system path with nothing expanded (no ``~``, no URL
    scheme), the form every Zarr and xarray call here is given: a ``~`` in ``--out`` is a
    directory of that name, as the user typed it."""
    return os.path.abspath(os.fspath(path))


def sha256(text: str) -> str:
    """Hex SHA-256 of a campaign's UTF-8 text."""
    return hashlib.sha256(text.encode()).hexdigest()


def same_campaign(a: str, b: str) -> bool:
    """Whether two campaign texts say the same thing: equal once parsed as TOML (comments,
    blank lines, key order and number spelling do not count), so a resume with a commented
    campaign file is allowed; the store keeps the text that created it."""
    from .spec import tomllib

    try:
        return tomllib.loads(a) == tomllib.loads(b)
    except (tomllib.TOMLDecodeError, RecursionError):
        return False


def store_chunk(campaign) -> int:
    """Realisations per store chunk Z: the smallest ``ensemble.chunk`` of the campaign."""
    return max(1, min(c.ensemble.chunk for c in campaign.cases))


def chunk_ranges(size: int, chunk: int) -> list[range]:
    """The store chunks ``[k Z, min((k + 1) Z, size))`` of a case of ``size`` realisations."""
    return [range(s, min(size, s + chunk)) for s in range(0, size, chunk)]


def per_wheel_variables() -> dict[str, str]:
    """Every per-realisation, per-wheel store variable -> its ``per_realisation`` key: the
    names of :data:`PER_WHEEL`, then the summaries' other keys under their own names."""
    from taichi_rail.records import N_STATS, per_realisation

    keys = per_realisation(np.zeros((0, 1, N_STATS)))
    out = dict(PER_WHEEL)
    out.update({k: k for k in keys if k not in PER_WHEEL.values()})
    return out


def _zarr():
    import zarr

    return zarr


def _quiet():
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.filterwarnings("ignore", message="Consolidated metadata")
    warnings.filterwarnings("ignore", message=".*does not have a Zarr V3 specification")
    warnings.filterwarnings("ignore", message="Failed to open Zarr store with consolidated")
    return ctx


def _sweep_coords(layouts: Sequence[CaseLayout]) -> dict[str, tuple[str, np.ndarray]]:
    coords = {}
    for k in sorted({k for lay in layouts for k in lay.sweep}):
        values = [lay.sweep.get(k) for lay in layouts]
        if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
               for v in values):
            arr = np.array([math.nan if v is None else float(v) for v in values])
        else:
            arr = np.array(["" if v is None else str(v) for v in values], dtype=object)
        coords[k] = ("case", arr)
    return coords


def create(path: str | Path, campaign, layouts: Sequence[CaseLayout], chunk: int,
           provenance: Mapping[str, Any]) -> Path:
    """Create an empty store at ``path`` (which must not exist) for ``layouts``.

    Small per-case variables (``static``, ``dt``, ``speed``, ``steps``, ``size``,
    ``history_time``) and the coordinates are written now; the per-realisation arrays are
    created full size with their fill value (no chunk written) and ``done`` all 0. The store
    is built under a temporary name beside ``path`` and renamed into place when complete.
    ``provenance``: ``arch``, ``threads``, ``scheduler``, ``precision`` of this run.
    """
    zarr = _zarr()
    path = Path(path)
    C = len(layouts)
    R = max(lay.size for lay in layouts)
    W = max(lay.n_w for lay in layouts)
    H = max(lay.histories for lay in layouts)
    S = max(lay.history_time.size for lay in layouts)
    K = max(len(chunk_ranges(lay.size, chunk)) for lay in layouts)

    def padded(values, shape):
        out = np.full((C,) + shape, np.nan)
        for i, v in enumerate(values):
            v = np.asarray(v, dtype=float)
            out[(i,) + tuple(slice(0, n) for n in v.shape)] = v
        return out

    small = {
        "static": (("case", "wheel"), padded([lay.static for lay in layouts], (W,))),
        "dt": (("case",), np.array([lay.dt for lay in layouts])),
        "speed": (("case",), np.array([lay.speed for lay in layouts])),
        "steps": (("case",), np.array([lay.steps for lay in layouts], dtype=np.int64)),
        "size": (("case",), np.array([lay.size for lay in layouts], dtype=np.int64)),
        "history_time": (("case", "sample"),
                         padded([lay.history_time for lay in layouts], (S,))),
    }
    coords: dict[str, Any] = {"case": [lay.index for lay in layouts],
                              "realisation": np.arange(R), "wheel": np.arange(W),
                              "history": np.arange(H), "sample": np.arange(S)}
    coords.update(_sweep_coords(layouts))
    ds = xr.Dataset(small, coords=coords)
    for name in small:
        if name in UNITS:
            ds[name].attrs["units"] = UNITS[name]
    text = campaign.text
    ds.attrs.update({
        "package": "taichi-rail", "version": taichi_rail.__version__,
        "campaign": campaign.name, "campaign_text": text, "campaign_sha256": sha256(text),
        "seed": int(campaign.seed),
        "seeds": "realisation r of case c draws from numpy.random.default_rng([seed, c, r])",
        "chunk": int(chunk),
        "arch": str(provenance.get("arch")), "threads": _json_int(provenance.get("threads")),
        "scheduler": str(provenance.get("scheduler") or "local"),
        "device": str(provenance.get("device") or ""),
        "precision": str(provenance.get("precision") or "f64"),
        "runs": json.dumps([_run_entry("create", provenance)]),
        "dt": json.dumps([lay.dt for lay in layouts]),
        "integrator": json.dumps([lay.integrator for lay in layouts]),
        "predicted": json.dumps({str(lay.index): lay.predicted for lay in layouts}),
        "smooth_rms": json.dumps({str(lay.index): lay.smooth_rms for lay in layouts}),
        "campaign_dir": str(getattr(campaign, "base", "") or ""),
        "measured_files": json.dumps(_measured_files(campaign)),
    })
    final, path = path, path.with_name(f"{creating_prefix(path)}{uuid.uuid4().hex[:8]}")
    ctx = _quiet()
    try:
        ds.to_zarr(literal(path), mode="w-", zarr_format=3, consolidated=False)
        group = zarr.open_group(literal(path), mode="r+")
        sweep = " ".join(k for k in coords if k not in ("case", "realisation", "wheel",
                                                         "history", "sample"))
        for name in per_wheel_variables():
            _new_array(group, name, (C, R, W), (1, chunk, W), ("case", "realisation", "wheel"),
                       sweep)
        _new_array(group, "unstable", (C, R), (1, chunk), ("case", "realisation"), sweep,
                   dtype=bool, fill=True)
        _new_array(group, "contact_force_peak", (C, R), (1, chunk), ("case", "realisation"),
                   sweep)
        for name in sorted({o for lay in layouts for o in lay.outputs} - {"contact_force_peak"}):
            _new_array(group, name, (C, R), (1, chunk), ("case", "realisation"), sweep)
        _new_array(group, "history_force", (C, H, S, W), (1, max(1, min(chunk, H)), S, W),
                   ("case", "history", "sample", "wheel"), sweep)
        chunks = group.create_group("chunks")
        _new_array(chunks, "done", (C, K), (1, 1), ("case", "chunk"), "", dtype=np.uint8,
                   fill=0)
        _new_array(chunks, "seconds", (C, K, len(PHASES)), (1, 1, len(PHASES)),
                   ("case", "chunk", "phase"), "")
        chunks["seconds"].attrs["phases"] = list(PHASES)
        _new_array(chunks, "digest", (C, K, DIGEST_WORDS), (1, 1, DIGEST_WORDS),
                   ("case", "chunk", "word"), "", dtype=np.uint64, fill=0)
        group.update_attributes({"chunk_arrays": json.dumps(_chunk_arrays(group)),
                                 "store_arrays": json.dumps(_store_arrays(group)),
                                 "digest_format": DIGEST_FORMAT})
        group = zarr.open_group(literal(path), mode="r+", use_consolidated=False)
        # read back, like the chunk digests: of what the store holds
        group.update_attributes({"store_digest": json.dumps(store_digests(group, path))})
        zarr.consolidate_metadata(literal(path))
    finally:
        ctx.__exit__(None, None, None)
    os.rename(path, final)  # atomic: a store exists complete or not at all
    return final


def json_attr(attrs: Mapping[str, Any], name: str, default: Any, path: str | Path,
              kind: type = dict) -> Any:
    """The attribute ``name`` of a store's root group, decoded from the JSON this version
    writes (``default`` where absent; ``kind``: the type it must decode to). A
    :class:`StoreError` naming the store and the attribute where it is not such JSON (edited
    by hand, or damaged), never a ``JSONDecodeError``."""
    if name not in attrs:
        return default
    try:
        value = json.loads(str(attrs[name]) or json.dumps(default))
    except (json.JSONDecodeError, RecursionError):
        value = None
    if not isinstance(value, kind):
        raise StoreError(f"store {str(path)!r}: its attribute {name!r} is not the JSON "
                         f"{kind.__name__} this version writes (edited or damaged); run "
                         "into a new --out")
    return value


NAME_MAX = 255
"""Longest file name [bytes] most file systems allow."""


def creating_prefix(path: Path) -> str:
    """The name prefix of the folder a new store is built in before it is renamed to
    ``path`` (``.NAME.creating-``, then 8 hex digits); for a name too long to take 19 more
    bytes (a 245-character store name failed on it), the name cut short with 8 hex digits
    of its SHA-256, so the prefix stays the store's own."""
    prefix = f".{path.name}.creating-"
    if len(os.fsencode(prefix)) + 8 <= NAME_MAX:
        return prefix
    digest = hashlib.sha256(os.fsencode(path.name)).hexdigest()[:8]
    return f".{os.fsdecode(os.fsencode(path.name)[:200])}~{digest}.creating-"


def glob_literal(text: str) -> str:
    """``text`` with the ``glob`` wildcards escaped."""
    return re.sub(r"([*?\[])", r"[\1]", text)


def _json_int(v) -> int:
    return -1 if v is None else int(v)


def _run_entry(kind: str, provenance: Mapping[str, Any]) -> dict:
    return {"kind": kind, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "arch": str(provenance.get("arch")), "threads": provenance.get("threads"),
            "scheduler": str(provenance.get("scheduler") or "local"),
            "device": str(provenance.get("device") or ""),
            "precision": str(provenance.get("precision") or "f64"),
            "version": taichi_rail.__version__}


def _new_array(group, name: str, shape, chunks, dims, sweep: str, *, dtype=np.float64,
               fill: Any = math.nan) -> None:
    attrs: dict[str, Any] = {}
    if sweep:
        attrs["coordinates"] = sweep
    unit = UNITS.get(name, OUTPUT_UNITS.get(name))
    if unit is not None:
        attrs["units"] = unit
    chunks = tuple(max(1, min(c, s)) if s else 1 for c, s in zip(chunks, shape, strict=True))
    group.create_array(name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
                       dimension_names=list(dims), attributes=attrs)


def check_resumable(path: str | Path, campaign, layouts: Sequence[CaseLayout],
                    chunk: int) -> None:
    """Raise :class:`StoreError` unless the store at ``path`` was created for the same
    campaign text, sizes and store chunk as this run."""
    path = Path(path)
    try:
        attrs = dict(_open_group(path, "r").attrs)
    except Exception as exc:  # noqa: BLE001 - any unreadable store is refused the same way
        raise StoreError(f"cannot resume {str(path)!r}: it is not a taichi-rail store "
                         f"({type(exc).__name__}); remove it or choose another --out") from None
    check_campaign_text(path)
    check_store_digest(path)
    check_structure(path)
    if (attrs.get("campaign_sha256") != sha256(campaign.text)
            and not same_campaign(str(attrs.get("campaign_text")), campaign.text)):
        raise StoreError(
            f"cannot resume {str(path)!r}: it was created by campaign "
            f"{attrs.get('campaign')!r} with another text (SHA-256 "
            f"{str(attrs.get('campaign_sha256'))[:12]}..., this file "
            f"{sha256(campaign.text)[:12]}...); run without --resume into a new --out, or "
            "resume with the campaign file that created it")
    check_measured_files(path, attrs, campaign)
    sizes = _open_group(path, "r")["size"][...].tolist()
    if sizes != [lay.size for lay in layouts] or int(attrs.get("chunk", -1)) != int(chunk):
        raise StoreError(
            f"cannot resume {str(path)!r}: it holds {sizes} realisations per case in chunks "
            f"of {attrs.get('chunk')}, this run asks for {[lay.size for lay in layouts]} in "
            f"chunks of {chunk}; resume with the same --size, or run into a new --out")


def _measured_files(campaign) -> dict[str, str]:
    files = getattr(campaign, "measured_files", None)
    return files() if callable(files) else {}


def check_measured_files(path: str | Path, attrs: Mapping[str, Any], campaign) -> None:
    """Raise :class:`StoreError` if a measured level file (``irregularity.file``) of the
    campaign is not the one the store was created with (its SHA-256 differs, or the file is
    another one): the realisations already stored rode the old profile."""
    stored = json_attr(attrs, "measured_files", {}, path)
    now = _measured_files(campaign)
    for name in sorted(set(stored) | set(now)):
        if stored.get(name) != now.get(name):
            was = str(stored.get(name) or "no such file")[:12]
            new = str(now.get(name) or "not read now")[:12]
            raise StoreError(
                f"cannot use {str(path)!r}: the measured profile irregularity.file "
                f"{name!r} differs from the one the store was created with (SHA-256 {was}..., "
                f"now {new}...); restore the file, or run into a new --out")


def check_absent(path: str | Path) -> None:
    """Raise :class:`StoreError` (saying how to fix it) if a store exists at ``path``."""
    if Path(path).exists():
        raise StoreError(f"store {str(path)!r} exists: pass --resume to continue it, or "
                         "remove it or choose another --out to start afresh")


def prepare(path: str | Path, campaign, layouts: Sequence[CaseLayout], chunk: int, *,
            resume: bool, provenance: Mapping[str, Any]) -> np.ndarray:
    """Create the store, or check and reopen it for a resume; return ``done`` (C, K) bool.

    Raises :class:`StoreError` when ``path`` exists and ``resume`` is false, or when a
    resumed store does not belong to this campaign (:func:`check_resumable`).
    """
    path = Path(path)
    leftovers = sorted(path.parent.glob(f"{glob_literal(creating_prefix(path))}*"))
    if leftovers:
        warnings.warn(f"{len(leftovers)} unfinished store creation(s) beside {str(path)!r} "
                      f"(e.g. {str(leftovers[0])!r}) left by a run killed while creating "
                      "the store; they hold no results and can be removed", stacklevel=2)
    if path.exists():
        if not resume:
            check_absent(path)
        check_resumable(path, campaign, layouts, chunk)
        for stale in path.rglob("*.partial"):
            stale.unlink(missing_ok=True)
        group = _open_group(path, "r+")
        for case_pos, k, why in damaged_chunks(path):
            warnings.warn(f"store {str(path)!r}: chunk {k} of case {case_pos} is damaged "
                          f"({why}): recomputing it", stacklevel=2)
            group["chunks/done"][case_pos, k] = 0
        with _locked(path):  # two resumes at once each kept one entry of the other's log
            group = _open_group(path, "r+")  # as the last resume left it
            runs = json_attr(group.attrs, "runs", [], path, list)
            new = {"runs": json.dumps(runs + [_run_entry("resume", provenance)])}
            if digest_format(group) >= DIGEST_FORMAT:
                # the run log and its digest in one write of the group's metadata (one
                # key, renamed into place): a kill leaves both old or both new
                digests = json_attr(group.attrs, "store_digest", {}, path)
                digests["attrs/runs"] = _item_digest("attrs/runs", new["runs"])
                new["store_digest"] = json.dumps(digests)
            group.update_attributes(new)
            _consolidate(path)
    else:
        create(path, campaign, layouts, chunk, provenance)
    return done_flags(path)


LOCK_NAME = "resume.lock"
"""The file in a store that a resume holds locked (``fcntl.flock``) while it adds its entry
to the run log: read, append and write are one step for concurrent resumes."""


@contextlib.contextmanager
def _locked(path: Path):
    """Hold the store's :data:`LOCK_NAME` exclusively (where ``fcntl`` exists)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (documented)
        yield
        return
    with open(path / LOCK_NAME, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _consolidate(path: Path) -> None:
    ctx = _quiet()
    try:
        _zarr().consolidate_metadata(literal(path))
    finally:
        ctx.__exit__(None, None, None)


def _open_group(path: Path, mode: str):
    ctx = _quiet()
    try:
        return _zarr().open_group(literal(path), mode=mode, use_consolidated=False)
    except Exception as exc:  # noqa: BLE001 - a missing, foreign or torn store: one message
        raise StoreError(f"store {str(path)!r} cannot be opened ({type(exc).__name__}): it "
                         "is not a taichi-rail store, or its metadata are damaged") from None
    finally:
        ctx.__exit__(None, None, None)


def done_flags(path: str | Path) -> np.ndarray:
    """``done`` (case, chunk) as bool: which store chunks are complete."""
    return _open_group(Path(path), "r")["chunks/done"][...].astype(bool)


def write_chunk(path: str | Path, case_pos: int, k: int, chunk: int, result) -> None:
    """Write store chunk ``k`` of the case at position ``case_pos`` from ``result`` (a
    ``chunks.CaseResult`` of exactly that chunk's realisations), then set its flag.

    Order: every per-realisation region, the history rows it holds, ``chunks/seconds``, and
    last ``done[case_pos, k] = 1`` (module docstring: "Atomicity and resume").
    """
    path = Path(path)
    group = _open_group(path, "r+")
    lo = k * chunk
    n = result.unstable.size
    nw = result.static.size
    s = result.summaries
    for name, key in per_wheel_variables().items():
        if key in s and name in group:
            group[name][case_pos, lo:lo + n, :nw] = s[key]
    group["unstable"][case_pos, lo:lo + n] = result.unstable
    peak = np.where(result.unstable, np.nan,
                    np.max(s["max"], axis=1) if s["max"].size else np.zeros(n))
    group["contact_force_peak"][case_pos, lo:lo + n] = peak
    outputs = getattr(result, "outputs", None) or {}
    added = False
    for name, values in outputs.items():
        if name == "contact_force_peak":
            continue
        if name not in group:
            C, R = group["unstable"].shape
            sweep = group["unstable"].attrs.get("coordinates", "")
            _new_array(group, name, (C, R), (1, chunk), ("case", "realisation"), sweep)
            added = True
        group[name][case_pos, lo:lo + n] = np.asarray(values, dtype=float)
    if added:
        _consolidate(path)
    h = result.history.shape[0]
    if h:
        S = result.history.shape[1]
        group["history_force"][case_pos, lo:lo + h, :S, :nw] = result.history
    timing = getattr(result, "timing", {}) or {}
    group["chunks/seconds"][case_pos, k, :] = np.array([timing.get(p, 0.0) for p in PHASES])
    if "chunks/digest" in group:
        # read back: the checksum is of what the store holds, exactly as a check reads it
        group["chunks/digest"][case_pos, k] = chunk_digest(group, case_pos, k,
                                                           digest_format(group))
    group["chunks/done"][case_pos, k] = 1


def _chunk_arrays(group) -> list[str]:
    """The arrays a store chunk writes a region of: every array with a ``realisation`` or
    ``history`` dimension, and ``chunks/seconds``."""
    names = [name for name in sorted(group.array_keys())
             if _dims(group[name])[1:2] in (("realisation",), ("history",))]
    return names + ["chunks/seconds"]


def _dims(array) -> tuple[str, ...]:
    return tuple(array.metadata.dimension_names or ())


def _store_arrays(group) -> list[str]:
    """The arrays ``store_digest`` covers: every array of the root group that no store chunk
    writes (``static``, ``dt``, ``speed``, ``steps``, ``size``, ``history_time`` and the
    coordinates, the sweep values among them)."""
    chunked = set(_chunk_arrays(group))
    return [name for name in sorted(group.array_keys()) if name not in chunked]


def digest_format(group) -> int:
    """The store's ``digest_format`` (:data:`DIGEST_FORMAT`; 1 or 0 for older stores)."""
    fmt = group.attrs.get("digest_format")
    if fmt is not None:
        return int(fmt) if isinstance(fmt, int) and not isinstance(fmt, bool) else -1
    return 1 if "chunks/digest" in group and "chunk_arrays" in group.attrs else 0


def _canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, ensure_ascii=True,
                      separators=(",", ":")).encode()


def _item_digest(key: str, value: Any) -> str:
    """Hex SHA-256 of one ``store_digest`` item: its key and its canonical JSON (an
    attribute) or dtype, shape and bytes (an array, strings as JSON)."""
    h = hashlib.sha256(f"taichi-rail store item {key}\n".encode())
    if isinstance(value, np.ndarray):
        h.update(f"{value.dtype.str}:{value.shape}\n".encode())
        if value.dtype.kind in "OUT":
            h.update(_canonical([str(v) for v in value.ravel().tolist()]))
        else:
            h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(_canonical(value))
    return h.hexdigest()


def _read_array(group, name: str, path: Path | None = None, index: Any = ...) -> np.ndarray:
    """``group[name][index]``, or :class:`StoreError` naming the array when it is missing
    or its Zarr chunks cannot be decoded (a flipped byte in a compressed chunk)."""
    try:
        return np.asarray(group[name][index])
    except Exception as exc:  # noqa: BLE001 - corrupt Zarr chunks raise many types
        where = f"store {str(path)!r}: " if path is not None else ""
        raise StoreError(f"{where}array {name!r} cannot be read ({type(exc).__name__}): "
                         "damaged or edited; run into a new --out") from None


def store_digests(group, path: Path | None = None) -> dict[str, str]:
    """``store_digest`` of a store as it is now: ``attrs/NAME`` for every attribute of the
    root group but ``store_digest`` itself, ``arrays/NAME`` for every array in its
    ``store_arrays`` attribute (read back from the store)."""
    out = {f"attrs/{k}": _item_digest(f"attrs/{k}", v) for k, v in group.attrs.items()
           if k != "store_digest"}
    for name in json_attr(group.attrs, "store_arrays", [], path or "store", list):
        out[f"arrays/{name}"] = _item_digest(f"arrays/{name}",
                                             _read_array(group, name, path))
    return out


def check_store_digest(path: str | Path) -> None:
    """Raise :class:`StoreError` naming the first small array or attribute that does not
    match ``store_digest`` (edited, added, removed or undecodable) in a store of
    :data:`DIGEST_FORMAT`; a store of an older format has none to check (its arrays are
    still read, so an undecodable one is named)."""
    path = Path(path)
    group = _open_group(path, "r")
    fmt = digest_format(group)
    if fmt not in (0, 1, DIGEST_FORMAT):
        raise StoreError(f"store {str(path)!r}: its digest_format "
                         f"{group.attrs.get('digest_format')!r} is not one this version reads "
                         f"(0, 1 or {DIGEST_FORMAT}): edited, or written by a newer "
                         "taichi-rail; it cannot be verified")
    if fmt < DIGEST_FORMAT:
        for name in ("case", "size", "static", "dt", "speed", "steps", "history_time"):
            if name in group:
                _read_array(group, name, path)
        return
    for name in ("store_digest", "store_arrays", "chunk_arrays"):
        if name not in group.attrs:
            raise StoreError(f"store {str(path)!r}: its attribute {name!r} is missing "
                             f"(removed or damaged) in a store of digest_format {fmt}; it "
                             "cannot be verified, run into a new --out")
    if "chunks/digest" not in group:
        raise StoreError(f"store {str(path)!r}: array 'chunks/digest' is missing (removed "
                         f"or damaged) in a store of digest_format {fmt}; it cannot be "
                         "verified, run into a new --out")
    listed = set(json_attr(group.attrs, "chunk_arrays", [], path, list)) | set(
        json_attr(group.attrs, "store_arrays", [], path, list))
    for name in sorted(set(group.array_keys()) - listed):
        # every array is created with the store; one added later is read by nothing that
        # was checked (an output array added by hand would be reported)
        raise StoreError(f"store {str(path)!r}: array {name!r} is not covered by its digests "
                         "(added after the store was created); run into a new --out")
    try:
        stored = json.loads(str(group.attrs["store_digest"]))
        assert isinstance(stored, dict)
    except Exception:  # noqa: BLE001 - not JSON, or not a mapping
        raise StoreError(f"store {str(path)!r}: its store_digest cannot be read (edited or "
                         "damaged); run into a new --out") from None
    now = store_digests(group, path)
    for key in sorted(set(stored) | set(now)):
        if stored.get(key) != now.get(key):
            kind, name = key.split("/", 1) if "/" in key else ("item", key)
            what = {"attrs": "attribute", "arrays": "array"}.get(kind, "item")
            how = ("is missing, but store_digest covers it" if key not in now
                   else "is not covered by store_digest" if key not in stored
                   else "does not match store_digest")
            raise StoreError(f"store {str(path)!r}: {what} {name!r} {how} (edited or "
                             "damaged); run into a new --out")


def chunk_digest(group, case_pos: int, k: int, fmt: int = DIGEST_FORMAT) -> np.ndarray:
    """SHA-256 (as :data:`DIGEST_WORDS` uint64) of store chunk ``k`` of the case at
    ``case_pos``: the name, shape and bytes of its region of every array in the store's
    ``chunk_arrays`` attribute (a deleted Zarr chunk reads back as the fill value, so it
    changes the digest; an unreadable one raises). From ``digest_format`` 2 on, the
    position ``(case_pos, k)`` and the chunk's realisations come first, so a chunk moved
    to another place, with its digest, does not match there."""
    chunk = int(group.attrs["chunk"])
    size = int(group["size"][case_pos])
    lo, hi = k * chunk, min(size, (k + 1) * chunk)
    h = hashlib.sha256()
    if fmt >= 2:
        h.update(f"taichi-rail chunk case_pos={case_pos} chunk={k} realisations={lo}:{hi}"
                 "\n".encode())
    for name in json_attr(group.attrs, "chunk_arrays", [], "store", list):
        array = group[name]
        if name == "chunks/seconds":
            region = array[case_pos, k]
        else:
            region = array[case_pos, lo:min(hi, array.shape[1])]
        region = np.ascontiguousarray(region)
        h.update(f"{name}:{region.dtype.str}:{region.shape}".encode())
        h.update(region.tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint64).copy()


def damaged_chunks(path: str | Path) -> list[tuple[int, int, str]]:
    """``(case_pos, k, why)`` of every chunk whose ``done`` flag is set but whose data do not
    match the checksum written with it (missing, truncated or altered Zarr chunks: what a
    power cut without fsync, a full disk or a hand edit can leave). A store written before
    checksums existed has none to check: ``[]``."""
    group = _open_group(Path(path), "r")
    fmt = digest_format(group)
    if "chunks/digest" not in group or "chunk_arrays" not in group.attrs:
        return []
    bad = []
    try:
        done = group["chunks/done"][...]
    except Exception as exc:  # noqa: BLE001 - an unreadable flag file: every chunk is suspect
        raise StoreError(f"store {str(path)!r}: its chunk flags cannot be read "
                         f"({type(exc).__name__}); run into a new --out") from None
    for case_pos, k in zip(*np.nonzero(done), strict=True):
        try:
            stored = group["chunks/digest"][case_pos, k]
            ok = np.array_equal(stored, chunk_digest(group, int(case_pos), int(k), fmt))
            why = "its data do not match the checksum written with its done flag"
        except Exception as exc:  # noqa: BLE001 - corrupt Zarr chunks raise many types
            ok, why = False, f"its data cannot be read ({type(exc).__name__})"
        if not ok:
            bad.append((int(case_pos), int(k), why))
    return bad


def verified(path: str | Path) -> bool:
    """Whether the store has the digests of :data:`DIGEST_FORMAT` (over every chunk, bound
    to its position, and over the small arrays and attributes); an older store, or one
    whose digests were removed, is *unverified* (docs/campaign.md, "Integrity")."""
    return digest_format(_open_group(Path(path), "r")) >= DIGEST_FORMAT


def check_integrity(path: str | Path, *, unverified: bool = False) -> bool:
    """Raise :class:`StoreError` naming the first damaged chunk (:func:`damaged_chunks`)
    and how to repair it, the first small array or attribute that does not match
    ``store_digest`` (:func:`check_store_digest`), or if the stored campaign text does not
    match its SHA-256. A store without the digests (:func:`verified`) is refused unless
    ``unverified`` (then what it has is still checked); returns whether it is verified."""
    check_campaign_text(path)
    check_store_digest(path)
    check_structure(path)
    check_campaign_describes_results(path)
    ok = verified(path)
    if not ok and not unverified:
        raise StoreError(f"store {str(path)!r} is unverified: it has no digests over its "
                         "small arrays and attributes and none bound to each chunk's position "
                         "(written before taichi-rail had them, or they were removed), so "
                         "edits cannot be found; `taichi-rail report STORE --unverified` "
                         "reports it marked unverified, a run into a new --out gives a "
                         "verified store")
    bad = damaged_chunks(path)
    if bad:
        case_pos, k, why = bad[0]
        chunk = int(_open_group(Path(path), "r").attrs["chunk"])
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise StoreError(f"store {str(path)!r}: chunk {k} of case {case_pos} (realisations "
                         f"{k * chunk}-{(k + 1) * chunk - 1}) is damaged{more}: {why}; "
                         "`taichi-rail run CAMPAIGN --out STORE --resume` recomputes it")
    return ok


def check_campaign_describes_results(path: str | Path) -> None:
    """Raise :class:`StoreError` unless the stored campaign text gives every case the
    wheels and static loads [N] the store holds (to 1e-9 relative): without digests nothing
    else ties the text to the numbers, and a text naming another vehicle (with a matching
    SHA-256) drew the report's labels and predictions for a train that was not run."""
    from taichi_rail.system import assemble_vehicle_part

    path = Path(path)
    group = _open_group(path, "r")
    campaign = campaign_of(path)
    stored = _read_array(group, "static", path)
    for pos, case in enumerate(campaign.cases):
        loads = np.asarray(assemble_vehicle_part(case.system)[2], dtype=float)
        row = stored[pos][np.isfinite(stored[pos])] if pos < stored.shape[0] else np.zeros(0)
        if row.shape != loads.shape or not np.allclose(row, loads, rtol=1e-9, atol=0.0):
            raise StoreError(f"store {str(path)!r}: its campaign text gives case "
                             f"{case.index} {loads.size} wheel(s) with static loads "
                             f"{np.round(loads[:4], 1).tolist()} N, the store holds "
                             f"{row.size} with {np.round(row[:4], 1).tolist()} N (edited or "
                             "damaged); run into a new --out")


REQUIRED = ("size", "static", "dt", "speed", "steps", "unstable", "history_force",
            "history_time", "chunks/done", "chunks/seconds")
"""Arrays every store has (per-wheel statistics and outputs are checked by the digests)."""


def check_structure(path: str | Path) -> None:
    """Raise :class:`StoreError` naming the first required array that is missing or whose
    shape does not fit the others (a hand-edited or foreign store)."""
    group = _open_group(Path(path), "r")
    try:
        names = set(group.array_keys()) | {f"chunks/{n}" for n in group["chunks"].array_keys()}
    except Exception:  # noqa: BLE001 - no chunks group, or an unreadable one
        names = set(group.array_keys())
    for name in REQUIRED:
        if name not in names:
            raise StoreError(f"store {str(path)!r}: array {name!r} is missing: not a complete "
                             "taichi-rail store; run into a new --out")
    try:
        C = group["size"].shape[0]
        R = int(np.max(group["size"][...])) if C else 0
        chunk = int(group.attrs["chunk"])
        K = -(-R // chunk)
        expected = {"static": (C,), "dt": (C,), "speed": (C,), "steps": (C,),
                    "unstable": (C, R), "chunks/done": (C, K), "chunks/seconds": (C, K)}
        for name, shape in expected.items():
            if group[name].shape[:len(shape)] != shape:
                raise StoreError(f"store {str(path)!r}: array {name!r} has shape "
                                 f"{group[name].shape}, expected {shape} for {C} cases of up "
                                 f"to {R} realisations in chunks of {chunk}; run into a new "
                                 "--out")
    except StoreError:
        raise
    except Exception as exc:  # noqa: BLE001 - unreadable small arrays or attributes
        raise StoreError(f"store {str(path)!r}: its layout cannot be read "
                         f"({type(exc).__name__}); run into a new --out") from None


def check_campaign_text(path: str | Path) -> None:
    """Raise :class:`StoreError` unless the store's ``campaign_text`` is there and matches
    its ``campaign_sha256``."""
    attrs = _open_group(Path(path), "r").attrs
    text, digest = attrs.get("campaign_text"), attrs.get("campaign_sha256")
    if not isinstance(text, str) or digest != sha256(text):
        raise StoreError(f"store {str(path)!r}: its campaign text is missing or does not "
                         "match its campaign_sha256 (edited or damaged); it cannot be read "
                         "or resumed, run into a new --out")


def read_case(path: str | Path, case_pos: int) -> dict[str, Any]:
    """The stored arrays of one case, trimmed to its wheels and to the realisations of its
    finished chunks (all of them in a complete store).

    Returns a mapping with ``index``, ``sweep``, ``static`` (n_w,) [N], ``dt`` [s],
    ``speed`` [m/s], ``steps``, ``size`` (realisations asked for), ``summaries``
    (``per_realisation`` keys, (R, n_w) each), ``unstable`` (R,), ``outputs`` (name -> (R,)),
    ``history`` (H, n_hist, n_w) [N], ``history_time`` (n_hist,) [s], ``timing`` (phase ->
    seconds summed over finished chunks), ``predicted``, ``smooth_rms`` (per wheel [N] or
    ``None``), ``done`` (K,) bool per chunk.
    """
    path = Path(path)
    group = _open_group(path, "r")
    attrs = group.attrs

    def read(name: str, *index: Any) -> np.ndarray:
        return _read_array(group, name, path, index)

    size = int(read("size", case_pos))
    static = read("static", case_pos)
    nw = int(np.sum(np.isfinite(static)))
    index = int(read("case", case_pos))
    K = len(chunk_ranges(size, int(attrs["chunk"])))
    done = read("chunks/done", case_pos, slice(0, K)).astype(bool)
    ok = np.repeat(done, int(attrs["chunk"]))[:size]
    summaries = {key: read(name, case_pos, slice(0, size), slice(0, nw))[ok]
                 for name, key in per_wheel_variables().items() if name in group}
    ht = read("history_time", case_pos)
    S = int(np.sum(np.isfinite(ht)))
    H = min(group["history_force"].shape[1], size)
    hist = (read("history_force", case_pos, slice(0, H), slice(0, S), slice(0, nw))[ok[:H]]
            if H else np.zeros((0, S, nw)))
    hist = hist[np.isfinite(hist).any(axis=(1, 2))]  # padding rows of cases keeping fewer
    outputs = {name: read(name, case_pos, slice(0, size))[ok] for name in group.array_keys()
               if name in OUTPUT_UNITS and name != "contact_force_peak"}
    # an output of another case's track (a campaign sweeping track.model) was never
    # written here: all fill values
    outputs = {k: v for k, v in outputs.items() if not (v.size and np.all(np.isnan(v)))}
    secs = read("chunks/seconds", case_pos, slice(0, K))
    timing = {p: float(np.sum(secs[done, i])) for i, p in enumerate(PHASES)}
    predicted = json_attr(attrs, "predicted", {}, path).get(str(index))
    smooth_rms = json_attr(attrs, "smooth_rms", {}, path).get(str(index))
    return {"index": index, "sweep": _case_sweep(path, case_pos), "static": static[:nw],
            "dt": float(read("dt", case_pos)), "speed": float(read("speed", case_pos)),
            "steps": int(read("steps", case_pos)), "size": size, "summaries": summaries,
            "unstable": read("unstable", case_pos, slice(0, size))[ok].astype(bool),
            "outputs": outputs, "history": hist, "history_time": ht[:S], "timing": timing,
            "predicted": predicted, "smooth_rms": smooth_rms, "done": done}


def _case_sweep(path: str | Path, case_pos: int) -> dict[str, Any]:
    """The sweep values of a case from the campaign text in the store (exact types)."""
    attrs = _open_group(Path(path), "r").attrs
    text = str(attrs["campaign_text"])
    return (dict(_campaign_cached(text, attrs.get("campaign_dir")).cases[case_pos].sweep)
            if text else {})


def _campaign_cached(text: str, base: str | None = None):
    from .spec import campaign_from_text

    return campaign_from_text(text, base or None)


def campaign_of(path: str | Path):
    """The campaign (``spec.Campaign``) a store was created from (its stored text; relative
    measured files from the folder recorded as ``campaign_dir``)."""
    attrs = _open_group(Path(path), "r").attrs
    campaign = _campaign_cached(str(attrs["campaign_text"]), attrs.get("campaign_dir"))
    check_measured_files(path, attrs, campaign)
    return campaign


def attributes(path: str | Path) -> dict[str, Any]:
    """The store's attributes, from the root group's own metadata (what ``store_digest``
    covers), not from the consolidated copy."""
    return dict(_open_group(Path(path), "r").attrs)


def open_store(path: str | Path) -> xr.Dataset:
    """Open a store lazily as an xarray Dataset (``xarray.open_zarr`` without dask chunks, so
    reading it never depends on a dask scheduler configured in this process)."""
    ctx = _quiet()
    try:
        return xr.open_zarr(literal(path), chunks=None)
    finally:
        ctx.__exit__(None, None, None)
