"""A campaign given as a Python mapping, written as TOML text.

The store keeps a campaign's TOML text (it is what a resumed run and every Dask worker
parse), so a campaign built in a notebook as a ``dict`` is written out as TOML first and
then parsed like a file: the dict and the file of the same content give the same campaign,
bit for bit. Only what TOML can hold is accepted: tables (``dict``), arrays of tables
(a list of dicts, e.g. ``train`` or ``defect``), arrays, strings, booleans, integers and
floats (numpy scalars and arrays are taken as their Python values and lists, a
``pathlib.Path`` as its text).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping
from typing import Any

from taichi_rail.errors import ModelError
from taichi_rail.precision import check_precision

from .spec import Campaign, CampaignError, check_nesting, load_campaign, tomllib

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not key:
        raise CampaignError(where or "campaign", key, "keys that are non-empty strings")
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _value(value: Any, where: str) -> str:
    if isinstance(value, os.PathLike):
        value = os.fspath(value)  # e.g. irregularity.file as a pathlib.Path
    elif hasattr(value, "tolist") and not isinstance(value, (list, tuple, dict)):
        value = value.tolist()  # a numpy array -> a list, a numpy scalar -> a Python scalar
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest text that reads back as the same double
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(k, where)} = {_value(v, f'{where}.{k}')}"
                               for k, v in value.items()) + "}"
    raise CampaignError(where, value, "a TOML value: table, array, string, boolean, integer "
                                      "or float")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(
        isinstance(v, Mapping) for v in value)


def to_toml(campaign: Mapping[str, Any]) -> str:
    """TOML text of a campaign mapping (sections as tables, lists of tables as arrays of
    tables, anything nested deeper as inline tables).

    Raises
    ------
    CampaignError
        Naming the key of a value TOML cannot hold, or if ``campaign`` is not a mapping of
        sections or nests deeper than :data:`ensembles.spec.MAX_NESTING`.
    """
    if not isinstance(campaign, Mapping):
        raise CampaignError("campaign", type(campaign).__name__,
                            "a mapping of sections (campaign, vehicle, track, ...)")
    check_nesting(campaign, "campaign")
    lines: list[str] = []
    for section, body in campaign.items():
        name = _key(section, "")
        if isinstance(body, Mapping):
            lines += [f"[{name}]"] + [f"{_key(k, section)} = {_value(v, f'{section}.{k}')}"
                                      for k, v in body.items()] + [""]
        elif _is_table_array(body):
            for i, entry in enumerate(body):
                lines += [f"[[{name}]]"] + [
                    f"{_key(k, section)} = {_value(v, f'{section}[{i}].{k}')}"
                    for k, v in entry.items()] + [""]
        else:
            raise CampaignError(str(section), body, "a table (dict) or an array of tables "
                                                    "(list of dicts)")
    return "\n".join(lines)


def with_precision(campaign: Campaign, precision: str | None) -> Campaign:
    """``campaign`` with ``run.precision = precision`` for every case (the ``--precision``
    of ``taichi-rail run`` and the ``precision`` keyword of :func:`ensembles.run`):
    ``campaign`` itself where ``precision`` is ``None`` or already its own, else the
    campaign parsed again from its TOML text with the key set (the store keeps that text,
    so a resumed run and every Dask worker run the same precision).

    Raises
    ------
    CampaignError
        For a value other than ``"f64"`` or ``"f32"``, for f32 where it is not offered
        (:func:`taichi_rail.precision.f32_refusal`), or where a swept ``run.precision``
        overrides the one asked for.
    """
    if precision is None or precision == campaign.precision:
        return campaign
    try:
        check_precision("precision", precision)
    except ModelError as exc:
        raise CampaignError(exc.key, exc.value, exc.allowed) from None
    raw = tomllib.loads(campaign.text)
    run = raw.setdefault("run", {})
    if not isinstance(run, dict):
        raise CampaignError("run", run, "a [run] table")
    run["precision"] = precision
    changed = load_campaign(to_toml(raw), base=campaign.base or None)
    if changed.precision != precision:
        raise CampaignError("precision", precision,
                            f"the campaign's swept run.precision = {changed.precision!r}, or "
                            "no override")
    return changed
