"""The track models' per-realisation outputs (``TrackModel.OUTPUTS``), from what a chunk
recorded: the per-wheel summaries (:func:`taichi_rail.records.per_realisation`) and the
track statistics (:attr:`taichi_rail.records.Records.track`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import fixed_mesh_model

OutputValue = Callable[[tuple[float, float] | None, dict[str, np.ndarray], np.ndarray],
                       "np.ndarray | None"]


def _rail_max(static_max, summaries, track_stats):
    rail = summaries.get("rail_max")
    if rail is None:
        return None
    return np.max(rail, axis=1) if rail.size else np.zeros(rail.shape[0])


def _probe(k: int, reference: int | None = None) -> OutputValue:
    def value(static_max, summaries, track_stats):
        v = track_stats[:, fixed_mesh_model.N_TRACK_STATS_BASE + k]
        return v if reference is None else v / static_max[reference]
    return value


def _column(k: int) -> OutputValue:
    return lambda static_max, summaries, track_stats: track_stats[:, k]


OUTPUT_VALUES: dict[str, OutputValue] = {
    "rail_displacement_max": _rail_max,
    "pad_force_max": _column(fixed_mesh_model.PAD_MAX),
    "ballast_force_max": _column(fixed_mesh_model.BALLAST_MAX),
    "rail_moment_max": _column(fixed_mesh_model.RAIL_MOMENT_MAX),
    "bridge_deflection_max": _probe(0),
    "bridge_moment_max": _probe(1),
    "impact_factor": _probe(0, 0),
    "impact_factor_moment": _probe(1, 1),
}
"""How each output name is computed from the static maxima (the bridge's mid-span
deflection [m] and moment [N m] under the same loads), the per-realisation summaries
(R, n_w) and the track statistics (R, n_track_stats): the largest rail displacement under
any wheel, a support or rail-moment column, a probe's maximum (the bridge's mid-span
deflection and moment, probes 0 and 1), or a probe over the static maximum of the same
loads."""


def track_outputs(names: tuple[str, ...], static_max: tuple[float, float] | None,
                  summaries: dict[str, np.ndarray], track_stats: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """The per-realisation outputs (R,) named in ``names`` (the track's ``OUTPUTS``), with
    ``static_max`` the static maxima of an impact factor's denominator (``None`` on tracks
    without)."""
    out: dict[str, np.ndarray] = {}
    for name in names:
        value = OUTPUT_VALUES[name](static_max, summaries, track_stats)
        if value is not None:
            out[name] = value
    return out
