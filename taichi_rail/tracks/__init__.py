"""Track models (docs/model.md §5) and their registry by campaign name."""

from __future__ import annotations

from ..errors import ModelError
from .base import TrackMatrices, TrackModel, TrackParameter, receptance_from_matrices
from .beam_fd import BeamFDTrack
from .bridge import BridgeTrack
from .discrete_masses import DiscreteMassTrack
from .fe_discrete import THESIS_MESH, FEDiscreteTrack
from .rigid import RigidTrack

TRACK_MODELS: dict[str, type[TrackModel]] = {
    cls.model: cls for cls in (RigidTrack, DiscreteMassTrack, BeamFDTrack, FEDiscreteTrack,
                               BridgeTrack)
}
"""Track models available in this version, by campaign ``track.model`` name."""

def track_class(model: str) -> type[TrackModel]:
    """The track class of campaign name ``model``.

    Raises
    ------
    ModelError
        For an unknown model.
    """
    if model not in TRACK_MODELS:
        raise ModelError("track.model", model, f"one of {sorted(TRACK_MODELS)}")
    return TRACK_MODELS[model]


def check_defects(track: TrackModel, kinds: tuple[str, ...]) -> None:
    """Refuse defect kinds ``track`` does not run (its ``DEFECTS``), naming ``defect.kind``
    and the tracks that do."""
    for kind in kinds:
        if kind not in track.DEFECTS:
            names = [n for n, cls in TRACK_MODELS.items() if kind in cls.DEFECTS]
            why = (" (the track with sleepers on ballast)" if kind == "hung-sleeper" else "")
            raise ModelError("defect.kind", kind,
                             f"a defect track {track.model!r} runs "
                             f"({', '.join(track.DEFECTS) or 'none'}); {kind} runs on "
                             f"{', '.join(names) or 'no track'}{why} only in this version")


def make_track(model: str, **parameters) -> TrackModel:
    """Build a track model by name with parameter overrides (SI units)."""
    return track_class(model).from_parameters(**parameters)


__all__ = ["THESIS_MESH", "TRACK_MODELS", "BeamFDTrack", "BridgeTrack", "DiscreteMassTrack",
           "FEDiscreteTrack", "RigidTrack", "TrackMatrices",
           "TrackModel", "TrackParameter", "check_defects", "make_track",
           "receptance_from_matrices", "track_class"]
