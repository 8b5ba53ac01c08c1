"""taichi-rail: ensemble solver for railway vehicle-track vertical dynamics.

The solver layer. Model descriptions (vehicles, contact, excitation, defects, supports,
tracks, the assembled system: numpy only) are apart from the engine that integrates them
(backend, initial state, fixed meshes, integrators, the Taichi kernels, packs, records, the
numpy reference); a description never imports the engine (docs/architecture.md). Importing
this package never imports Taichi.
"""

from .contact import DEFAULT_C_H, HertzContact, linear_hertz_stiffness
from .errors import ModelError
from .excitation import PSD_NAMES, TrackPSD, TrigSeries, generate_profiles, make_psd
from .system import LinearSystem, System, assemble
from .tracks import TRACK_MODELS, make_track
from .vehicles import VEHICLE_PRESETS, Train, Vehicle, assemble_train, vehicle_preset

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_C_H", "PSD_NAMES", "TRACK_MODELS", "VEHICLE_PRESETS", "HertzContact", "LinearSystem",
    "ModelError", "System", "Train", "TrackPSD", "TrigSeries", "Vehicle", "__version__",
    "assemble", "assemble_train", "generate_profiles", "linear_hertz_stiffness", "make_psd",
    "make_track", "vehicle_preset",
]
