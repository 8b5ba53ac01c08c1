"""The catalogue that ``taichi-rail presets`` prints: vehicles, tracks and PSDs (SI)."""

from __future__ import annotations

from taichi_rail.excitation import CLASSED_PSDS, GERMAN_AV, make_psd
from taichi_rail.precision import F32_MAX_STEPS, F32_PAIRS, PRECISIONS
from taichi_rail.tracks import TRACK_MODELS
from taichi_rail.vehicles import (
    MOVING_FORCE_LISTS,
    MOVING_FORCE_PARAMETERS,
    VEHICLE_PRESETS,
    MovingForces,
    assemble_train,
)


def catalogue() -> dict:
    """Vehicles (parameters, units, source, static wheel loads), tracks and PSDs (constants,
    band [rad/m] and variance over the band [m²], per class where classed), and the compute
    devices (:func:`taichi_rail.devices.describe`: the CPU, a CUDA device, the Vulkan devices
    and what ``--arch auto`` picks) and where ``run.precision = "f32"`` is offered
    (:func:`precision_catalogue`)."""
    vehicles = {}
    for name, preset in VEHICLE_PRESETS.items():
        model = assemble_train(preset.build())
        vehicles[name] = {
            "source": preset.source,
            "parameters": {k: {"value": p.value, "unit": p.unit, "meaning": p.meaning}
                           for k, p in preset.parameters.items()},
            "wheelsets": int(model.n_wheels),
            "static_wheel_loads": [float(x) for x in model.static_loads],
            "wheel_positions": [float(x) for x in model.wheel_x],
        }
    mf = MovingForces()
    vehicles[MovingForces.name] = {
        "source": MovingForces.source,
        "parameters": {k: {"value": getattr(mf, k), "unit": u, "meaning": m}
                       for k, (u, m) in MOVING_FORCE_PARAMETERS.items()},
        "lists": {k: {"value": list(getattr(mf, k)), "unit": u, "meaning": m}
                  for k, (u, m) in MOVING_FORCE_LISTS.items()},
        "wheelsets": int(mf.count),
        "static_wheel_loads": [float(x) for x in mf.static_loads],
        "wheel_positions": [float(x) for x in mf.wheel_x]}
    tracks = {name: {"source": cls.source,
                     "parameters": {k: {"value": p.value, "unit": p.unit, "meaning": p.meaning}
                                    for k, p in cls.PARAMETERS.items()}}
              for name, cls in TRACK_MODELS.items()}
    psds = {}
    for name in CLASSED_PSDS:
        entries = {str(c): make_psd(name, c).describe() for c in range(1, 7)}
        first = entries["1"]
        psds[name] = {"source": first["source"], "band": first["band"],
                      "classes": {c: {"variance": e["variance"], "constants": e["constants"]}
                                  for c, e in entries.items()}}
    for name in GERMAN_AV:
        psds[name] = make_psd(name).describe()
    from taichi_rail.devices import describe

    return {"vehicles": vehicles, "tracks": tracks, "psds": psds, "devices": describe(),
            "precision": precision_catalogue()}


def precision_catalogue() -> dict:
    """``run.precision``'s values and where ``"f32"`` is offered (:mod:`taichi_rail.precision`):
    ``values``, ``f32_pairs`` ([track, integrator] lists) and ``f32_max_steps``."""
    return {"values": list(PRECISIONS),
            "f32_pairs": [list(p) for p in sorted(F32_PAIRS)],
            "f32_max_steps": F32_MAX_STEPS}


def format_catalogue(cat: dict) -> str:
    """Plain-text rendering of :func:`catalogue`."""
    lines = ["Vehicles (override any parameter by name in [vehicle]):"]
    for name, v in cat["vehicles"].items():
        loads = ", ".join(f"{x / 1e3:.3f}" for x in v["static_wheel_loads"])
        lines.append(f"  {name:12s} {v['source']}")
        lines.append(f"  {'':12s} static wheel loads [kN]: {loads}")
        for k, p in v["parameters"].items():
            lines.append(f"  {'':12s}   {k:12s} = {p['value']:<12g} [{p['unit']}] {p['meaning']}")
    lines.append("Tracks (override any parameter by name in [track]):")
    for name, t in cat["tracks"].items():
        lines.append(f"  {name:16s} {t['source']}")
        for k, p in t["parameters"].items():
            value = p["value"]
            shown = f"{value!s:<12}" if isinstance(value, (bool, str)) else f"{value:<12g}"
            lines.append(f"  {'':16s}   {k:8s} = {shown} [{p['unit']}] {p['meaning']}")
    lines.append("Irregularity PSDs (one-sided, Omega in rad/m; variance over the band):")
    for name, p in cat["psds"].items():
        band = "[{:.4g}, {:.4g}] rad/m".format(*p["band"])
        if "classes" in p:
            var = ", ".join(f"{c}: {e['variance']:.4g}" for c, e in p["classes"].items())
            lines.append(f"  {name:12s} band {band}; variance [m^2] by class {var}")
        else:
            lines.append(f"  {name:12s} band {band}; variance {p['variance']:.4g} m^2")
        lines.append(f"  {'':12s} {p['source']}")
    dev = cat.get("devices")
    if dev:
        lines.append(f"Devices (--arch auto picks {dev['auto']}):")
        lines.append(f"  cpu          {dev['cpu']}")
        lines.append(f"  cuda         {dev['cuda'] or 'none'}")
        for d in dev["vulkan"]:
            f64 = "f64" if d["float64"] else "no f64"
            lines.append(f"  vulkan {d['index']:<5} {d['name']} ({d['type']}, Vulkan {d['api']}, "
                         f"{f64})")
        if not dev["vulkan"]:
            lines.append("  vulkan       none")
    prec = cat.get("precision")
    if prec:
        pairs = ", ".join(f"{i} on {t}" for t, i in prec["f32_pairs"])
        lines.append(f"Precision (run.precision, --precision): {' or '.join(prec['values'])}; "
                     f"f32 for {pairs}, up to {prec['f32_max_steps']} time steps "
                     "(needs no f64 on a Vulkan device)")
    return "\n".join(lines)
