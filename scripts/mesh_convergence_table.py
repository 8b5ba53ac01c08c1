"""Mesh convergence of the shipped discretely-supported-track results (docs/model.md §5.4, §5.5).

Each shipped campaign below is reduced to one representative case (the case the thesis tables
quote) and run through the public API (``import ensembles as tr``) for every mesh
``(elements_per_bay, interior_flexibility)`` of :data:`MESHES`; ``(2, False)`` is the thesis
mesh and ``(8, True)`` the reference. The quantities (SI units: forces in N, displacements in
m, impact factors dimensionless) and each run's wall time [s] are printed as a Markdown table
with the relative change from the thesis mesh and from the reference, and written to
``/tmp/convergence_table.md`` and ``/tmp/convergence_table.json`` after every campaign (so a
partial table survives an interrupted run).

Cases:

* ``ch6_hung_sleeper.toml``: one hung sleeper (35) at 40 m/s: contact-force peak [N], rail
  displacement maximum [m];
* ``ch6_ballast_stiffness.toml``: 4 x ballast stiffness at 40 m/s: σ_P, force maximum and
  minimum and range, front wheel [N];
* ``ch6_dipped_joint.toml``: the thesis case (apex mid-bay at 21.0 m) at 40 m/s: contact-force
  peak [N];
* ``ch7_track_on_bridge.toml``: smooth rail at 40 m/s: the impact factors of the mid-span
  deflection and moment [-], the contact-force peak [N] and σ_P of each wheel [N];
* ``ch6_random_profile.toml``: 40 m/s, ``--realisations`` realisations: σ_P with its 95 % CI,
  the smooth twin's sleeper-passing RMS, the predicted total σ_P and the random part (the
  Monte Carlo's with its CI, the predicted), front wheel [N].

Usage (from the checkout root)::

    PYTHONPATH=. python scripts/mesh_convergence_table.py [--only hung ballast dipped track
        random] [--realisations 4] [--skip-8-false] [--render]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import tomllib

CAMPAIGNS = Path(__file__).resolve().parent.parent / "ensembles" / "campaigns"
MESHES: list[tuple[int, bool]] = [(2, False), (2, True), (4, True), (6, True), (8, True),
                                  (8, False)]
"""``(elements_per_bay, interior_flexibility)``: thesis first, reference (8, True)."""
THESIS: tuple[int, bool] = (2, False)
REFERENCE: tuple[int, bool] = (8, True)
MD_OUT = Path("/tmp/convergence_table.md")
JSON_OUT = Path("/tmp/convergence_table.json")


def _load(file: str, overrides: dict[str, Any], size: int = 1) -> dict[str, Any]:
    """The campaign ``file`` as a dict, without its sweeps, with ``overrides`` (``"table.key"``
    to value; an array of tables takes it on its first entry, as a sweep does) and
    ``size`` realisations in one chunk."""
    with open(CAMPAIGNS / file, "rb") as f:
        d = tomllib.load(f)
    d.pop("sweep", None)
    d["ensemble"] = {"size": size, "chunk": size}
    for key, value in overrides.items():
        table, field = key.split(".", 1)
        target = d.setdefault(table, {})
        if isinstance(target, list):
            target = target[0]
        target[field] = value
    return d


def _mesh_overrides(mesh: tuple[int, bool]) -> dict[str, Any]:
    """The track keys of ``mesh`` (``fe-discrete`` and the bridge's rail alike)."""
    elements, flag = mesh
    return {"track.interior_flexibility": flag, "track.elements_per_bay": elements}


def _front(ds: Any, name: str) -> float:
    """Variable ``name`` of case 0, front wheel (wheel 0) where it has a wheel axis."""
    if name not in ds:
        return math.nan
    v = ds[name].isel(case=0)
    if "wheel" in v.dims:
        v = v.isel(wheel=0)
    return float(v.values)


def hung(ds: Any) -> dict[str, float]:
    """Hung sleeper: contact-force peak [N] and rail displacement maximum [m]."""
    return {"contact-force peak [N]": _front(ds, "output_contact_force_peak_max"),
            "rail displacement max [m]": _front(ds, "output_rail_displacement_max_max")}


def ballast(ds: Any) -> dict[str, float]:
    """4 x ballast: σ_P, maximum, minimum and range of the front wheel's force [N]."""
    mx, mn = _front(ds, "max_max"), _front(ds, "min_min")
    return {"σ_P front [N]": _front(ds, "std_estimate"), "P max front [N]": mx,
            "P min front [N]": mn, "P range front [N]": mx - mn}


def dipped(ds: Any) -> dict[str, float]:
    """Dipped joint: contact-force peak [N] (both wheels)."""
    return {"contact-force peak [N]": _front(ds, "output_contact_force_peak_max")}


def bridge(ds: Any) -> dict[str, float]:
    """Track on the bridge: the impact factors of deflection and moment [-], the
    contact-force peak [N] and σ_P of every wheel [N]."""
    out = {"impact factor [-]": _front(ds, "output_impact_factor_mean"),
           "impact factor of the moment [-]": _front(ds, "output_impact_factor_moment_mean"),
           "contact-force peak [N]": _front(ds, "output_contact_force_peak_max")}
    sigma = ds["std_estimate"].isel(case=0).values
    for j, value in enumerate(sigma):
        out[f"σ_P wheel {j} [N]"] = float(value)
    return out


def random_profile(ds: Any) -> dict[str, float]:
    """Random profile: σ_P with its 95 % CI, smooth twin's sleeper-passing RMS, predicted
    total σ_P, and the random part (MC with its CI, predicted), front wheel [N]."""
    return {"σ_P front [N]": _front(ds, "std_estimate"),
            "σ_P CI95 low [N]": _front(ds, "std_ci95_low"),
            "σ_P CI95 high [N]": _front(ds, "std_ci95_high"),
            "smooth sleeper-passing RMS front [N]": _front(ds, "sleeper_passing_rms"),
            "predicted total σ_P front [N]": _front(ds, "predicted_std"),
            "σ_P random part front [N]": _front(ds, "std_random_estimate"),
            "σ_P random part CI95 low [N]": _front(ds, "std_random_ci95_low"),
            "σ_P random part CI95 high [N]": _front(ds, "std_random_ci95_high"),
            "predicted random part front [N]": _front(ds, "predicted_sigma_P_random")}


def cases(realisations: int) -> list[tuple[str, str, dict[str, Any], int,
                                           Callable[[Any], dict[str, float]]]]:
    """``(label, file, overrides, size, extractor)`` per campaign, cheap first."""
    return [
        ("hung sleeper [35], 40 m/s", "ch6_hung_sleeper.toml",
         {"defect.sleepers": [35], "run.speed": 40.0}, 1, hung),
        ("ballast 4x, 40 m/s", "ch6_ballast_stiffness.toml",
         {"track.k_ballast": 1.864e8, "run.speed": 40.0}, 1, ballast),
        ("dipped joint apex 21.0 m, 40 m/s", "ch6_dipped_joint.toml",
         {"defect.position": 21.0, "run.speed": 40.0}, 1, dipped),
        ("track on bridge, smooth, 40 m/s", "ch7_track_on_bridge.toml",
         {"run.speed": 40.0, "irregularity.psd": "none"}, 1, bridge),
        (f"random profile class 4, 40 m/s, {realisations} realisations",
         "ch6_random_profile.toml", {"run.speed": 40.0}, realisations, random_profile),
    ]


def _mesh_name(mesh: tuple[int, bool]) -> str:
    return f"({mesh[0]}, {mesh[1]})"


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    a = abs(v)
    return f"{v:.0f}" if a >= 1e4 else f"{v:.2f}" if a >= 100 else f"{v:.5g}"


def _short(error: str) -> str:
    """The first clause of a recorded error (a refusal's list of allowed keys left off)."""
    return error.split(": expected")[0]


def _rel(v: Any, ref: Any) -> str:
    if not isinstance(v, float) or not isinstance(ref, float) or not math.isfinite(v) \
            or not math.isfinite(ref) or ref == 0:
        return "–"
    return f"{100 * (v - ref) / ref:+.2f} %"


def render(results: dict[str, dict[str, Any]], meshes: list[tuple[int, bool]]) -> str:
    """Markdown: per campaign a table of values (rows quantities, columns meshes, the wall
    time [s] last) and one of the relative changes from the thesis mesh / the reference."""
    names = [_mesh_name(m) for m in meshes]
    head = "| quantity | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    lines = ["# Mesh convergence, fe-discrete and the track on the bridge", "",
             f"Columns: (elements_per_bay, interior_flexibility); thesis {_mesh_name(THESIS)},"
             f" reference {_mesh_name(REFERENCE)}. Front wheel unless stated; walls [s] are"
             " the whole `tr.run` on a shared 2-core CPU (compiling included); dt is the"
             " step the step rule chose.", ""]
    for label, per_mesh in results.items():
        quantities = list(dict.fromkeys(q for r in per_mesh.values()
                                        for q in r.get("values", {})))
        lines += [f"## {label}", "", head.rstrip("\n")]
        for q in quantities + ["wall [s]", "dt [s]"]:
            cells = []
            for n in names:
                r = per_mesh.get(n)
                if r is None:
                    cells.append("not run")
                elif "error" in r:
                    cells.append(f"failed: {_short(r['error'])}" if q == quantities[0]
                                 else "–")
                elif q == "wall [s]":
                    cells.append(f"{r['wall']:.1f}")
                elif q == "dt [s]":
                    cells.append(f"{r['dt']:.3g}")
                else:
                    cells.append(_fmt(r["values"][q]))
            lines.append(f"| {q} | " + " | ".join(cells) + " |")
        lines += ["", "Relative change, from the thesis mesh / from the reference:", "",
                  head.rstrip("\n")]
        for q in quantities:
            cells = []
            t = per_mesh.get(_mesh_name(THESIS), {}).get("values", {}).get(q)
            ref = per_mesh.get(_mesh_name(REFERENCE), {}).get("values", {}).get(q)
            for n in names:
                v = per_mesh.get(n, {}).get("values", {}).get(q)
                cells.append(f"{_rel(v, t)} / {_rel(v, ref)}" if v is not None else "–")
            lines.append(f"| {q} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Run the campaigns for every mesh, printing and writing the table after each."""
    import ensembles as tr

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="*", default=None,
                   help="campaign labels' first words: hung ballast dipped track random")
    p.add_argument("--realisations", type=int, default=4)
    p.add_argument("--skip-8-false", action="store_true")
    p.add_argument("--render", action="store_true",
                   help="only rewrite the Markdown table from the JSON file")
    args = p.parse_args(argv)
    meshes = [m for m in MESHES if not (args.skip_8_false and m == (8, False))]
    if args.render:
        saved = json.loads(JSON_OUT.read_text())
        meshes = [(int(e), bool(f)) for e, f in saved["meshes"]]
        MD_OUT.write_text(render(saved["results"], meshes))
        print(MD_OUT.read_text())
        return
    results: dict[str, dict[str, Any]] = {}
    if JSON_OUT.is_file():  # keep earlier campaigns of a run with --only
        results = json.loads(JSON_OUT.read_text()).get("results", {})
    with tempfile.TemporaryDirectory() as tmp:
        for label, file, overrides, size, extract in cases(args.realisations):
            if args.only and label.split()[0] not in args.only:
                continue
            per_mesh: dict[str, Any] = {}
            results[label] = per_mesh
            for mesh in meshes:
                name = _mesh_name(mesh)
                d = _load(file, {**overrides, **_mesh_overrides(mesh)}, size)
                out = Path(tmp) / f"{file[:-5]}_{mesh[0]}_{int(mesh[1])}.zarr"
                t0 = time.perf_counter()
                try:
                    res = tr.run(tr.load_campaign(d), out=out, arch="cpu")
                    wall = time.perf_counter() - t0
                    per_mesh[name] = {"values": extract(res), "wall": wall,
                                      "integration": _front(res, "timing_integration"),
                                      "dt": _front(res, "dt")}
                except Exception as exc:  # recorded in the table, as the brief asks
                    reason = " ".join(str(exc).split())[:200] or type(exc).__name__
                    per_mesh[name] = {"error": f"{type(exc).__name__}: {reason}",
                                      "wall": time.perf_counter() - t0}
                    traceback.print_exc()
                print(label, name, per_mesh[name], flush=True)
                JSON_OUT.write_text(json.dumps({"meshes": [list(m) for m in meshes],
                                                "results": results}, indent=1))
                MD_OUT.write_text(render(results, meshes))
    print(render(results, meshes))


if __name__ == "__main__":
    main()
