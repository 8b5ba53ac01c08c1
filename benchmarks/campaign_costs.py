"""What each shipped campaign costs on this machine, at its own size: a markdown table.

For every campaign ``ensembles/campaigns/*.toml`` (or ``--campaigns a,b`` by file stem),
every case as the campaign defines it (``ensemble.size`` realisations, its own
``run.distance``; ``--integrator NAME`` replaces ``run.integrator`` of every case):

1. every case is planned (:func:`ensembles.case_plan.plan_case`: ``dt`` [s], steps); the
   total realisation-steps are ``sum(steps x ensemble.size)`` over the cases;
2. the cases are grouped into *kinds*: the same compiled kernel (track hook key, wheels,
   Hertz law, integrator, wheel flats, moving forces, vehicle coupling pattern: what
   :class:`taichi_rail.kernels.contract.KernelShape` keys on), the same ``dt`` and the same
   realisations per kernel launch ``R = min(ensemble.size, store chunk)`` (the runner
   launches one store chunk, :func:`ensembles.store.store_chunk`, at a time: a case of 1
   realisation fills one lane of one pack and runs far below a case of 256);
3. the first case of each kind is sampled through the production path,
   :func:`ensembles.chunks.run_case` with ``R`` realisations and its **own plan** (same
   model, same ``dt``) cut to fewer steps, with the recording window scaled in proportion
   (``warmup < distance`` stays true): a first call of ``min(steps, 1000)`` steps (it
   compiles the kernel, or loads it from Taichi's offline cache: "first call", cold only
   with an empty cache), a warm call of the same length, and, if that took less than
   ``--sample-seconds``, one more warm call lengthened to about that long (never beyond
   the case's steps). ``R`` is the production launch size, not fewer, because the rate
   depends on it (packs of realisations per lane, and packs per thread); ``--sample-size
   N`` caps it (faster, but the rate of a capped kind is that of ``N`` realisations);
4. the rate [realisation-steps/s] is ``R x steps / integration seconds`` of the longest
   warm call (``CaseResult.timing["integration"]``, :class:`ensembles.chunks.Timer`);
5. the wall time is **extrapolated**: planning (measured, every case) + per case
   ``size x steps / rate`` + ``size x`` the per-realisation set-up (profile sampling,
   defect inputs, static start, measured on up to 16 realisations at the case's full
   travel; on the flat wagon it costs about as much as the integration) + the
   frequency-domain prediction the runner stores once per case (measured once per kind)
   + the first-call overhead (first call minus warm call of the same length) once per
   distinct kernel (in this process: a kernel an earlier campaign of the same run
   compiled counts as warm). Store writes are not counted. With ``--full`` a campaign whose
   extrapolated time is below ``--full-below SECONDS`` (default 0: never) is run whole
   through :func:`ensembles.runner.run_campaign` into a temporary store, and its
   **measured** wall time is reported instead (its kernels already compiled by the sample;
   the JSON adds the run's seconds per phase as ``full_timing``).

Run (in the checkout root): ``python -m benchmarks costs [--campaigns a,b] [--integrator
rk4] [--threads N] [--seed S] [--sample-size N] [--sample-seconds S] [--full --full-below
S] [--json F] [--markdown F]``; ``python -m benchmarks costs --compare BEFORE.json
AFTER.json`` prints two such runs side by side with the ratio of their wall times.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

CAMPAIGN_DIR = Path(__file__).resolve().parents[1] / "ensembles" / "campaigns"
"""The shipped campaigns of this checkout."""

FIRST_STEPS = 1000
"""Steps of the first (compiling) and the first warm sample call (one kernel launch:
:data:`ensembles.chunks.SEGMENTS` launches have at least 1000 steps each)."""

SAMPLE_SECONDS = 1.0
"""Default target integration time [s] of the lengthened warm call."""

SETUP_REALISATIONS = 16
"""Realisations on which the per-realisation set-up is timed (one inverse-FFT batch,
:data:`ensembles.sampling.BATCH`)."""


@dataclasses.dataclass
class Kind:
    """One sampled kind of case (module docstring, step 2).

    Attributes
    ----------
    kind: number in the campaign. label: readable description. key: the grouping key.
    kernel: number of its compiled kernel in the campaign. case: index of the sampled case.
    realisations: R per call. first_steps, steps: steps of the first and of the timed call.
    first_call_s, warm_s: wall time [s] of the first call and of a warm call of the same
    length. integration_s: integration time [s] of the timed call. rate: realisation-steps/s.
    setup_s: set-up [s] per realisation at ``setup_travel`` [m]. predict_s: prediction [s]
    (0 without one).
    """

    kind: int
    label: str
    key: tuple = dataclasses.field(repr=False)
    kernel: int
    case: int
    realisations: int
    first_steps: int = 0
    steps: int = 0
    first_call_s: float = 0.0
    warm_s: float = 0.0
    integration_s: float = 0.0
    rate: float = 0.0
    setup_s: float = 0.0
    setup_travel: float = 0.0
    predict_s: float = 0.0

    def overhead(self) -> float:
        """First-call overhead [s]: the first call minus a warm call of the same length."""
        return max(0.0, self.first_call_s - self.warm_s)

    def to_json(self) -> dict[str, Any]:
        """Its fields without the key, the overhead added."""
        d = dataclasses.asdict(self)
        d.pop("key")
        return {**d, "first_call_overhead_s": self.overhead()}


# ---------------------------------------------------------------------------- cases


def integrator_names() -> list[str]:
    """The integrators the engine has (:data:`taichi_rail.integrators.INTEGRATORS`, read at
    run time)."""
    from taichi_rail.integrators import INTEGRATORS

    return sorted(INTEGRATORS)


def with_integrator(case, name: str):
    """``case`` with ``run.integrator = name``: rebuilt through the campaign spec from its
    TOML table (``case.raw``), so a name the spec resolves (or refuses) is treated as in a
    campaign file; an engine integrator the spec does not list yet is set directly.

    Raises
    ------
    ModelError
        If neither the spec nor the engine knows ``name``.
    """
    from ensembles import spec

    if case.raw:
        raw = copy.deepcopy(case.raw)
        raw.setdefault("run", {})["integrator"] = name
        try:
            return spec.parse_case(case.index, raw, dict(case.sweep))
        except spec.CampaignError:
            if name not in integrator_names():
                raise
    elif name not in integrator_names():
        from taichi_rail.errors import ModelError

        raise ModelError("--integrator", name, f"one of {integrator_names()}")
    return dataclasses.replace(case, run=dataclasses.replace(case.run, integrator=name))


def load(path: Path, integrator: str | None):
    """The campaign at ``path``, every case with ``integrator`` if given."""
    from ensembles.spec import load_campaign

    campaign = load_campaign(path)
    if integrator is None:
        return campaign
    return dataclasses.replace(campaign, cases=tuple(with_integrator(c, integrator)
                                                     for c in campaign.cases))


def campaign_paths(names: Iterable[str] | None) -> list[Path]:
    """The shipped campaign files, or those named by stem (``ValueError`` for an unknown
    one)."""
    shipped = {p.stem: p for p in sorted(CAMPAIGN_DIR.glob("*.toml"))}
    if names is None:
        return list(shipped.values())
    unknown = [n for n in names if n not in shipped]
    if unknown:
        raise ValueError(f"--campaigns: {unknown} not among {sorted(shipped)}")
    return [shipped[n] for n in names]


def vehicle_label(system) -> str:
    """The vehicle names of ``system`` (``2 x class-181`` style for repeats)."""
    vehicles = getattr(system.train, "vehicles", None)
    if vehicles is None:
        return system.train.name
    names = [v.name for v in vehicles]
    return "+".join(n if names.count(n) == 1 else f"{names.count(n)} x {n}"
                    for n in dict.fromkeys(names))


def contact_label(plan) -> str:
    """``moving forces``, ``hertz-linear`` or ``hertz`` (``+ wheel flat``)."""
    model = plan.model
    law = ("moving forces" if model.prescribed else
           "hertz-linear" if model.linear else "hertz")
    return law + (" + wheel flat" if plan.defects.flats else "")


def kernel_key(case, plan) -> tuple:
    """What the compiled kernel of ``case`` depends on (module docstring, step 2)."""
    import numpy as np

    model = plan.model
    hook = model.track_hook_type()(model)
    coupling = ((np.asarray(model.A_K) != 0) | (np.asarray(model.A_C) != 0),
                np.asarray(model.W) != 0)
    return (plan.track_model, hook.key, model.n_w, bool(model.linear),
            bool(model.prescribed), bool(plan.defects.flats), case.run.integrator,
            tuple(np.packbits(a).tobytes() for a in coupling), hook.n_t)


def launch_size(case, chunk: int) -> int:
    """Realisations per kernel launch of ``case`` in a campaign whose store chunk is
    ``chunk``."""
    return min(case.ensemble.size, chunk)


# ---------------------------------------------------------------------------- sampling


def shortened(case, plan, steps: int):
    """``(case, plan)`` cut to ``steps`` steps: same model and ``dt``, the recording window
    scaled in proportion (at least the last step recorded), ``run.distance``/``warmup``
    [m] to match."""
    from taichi_rail.records import RECORD_FOREVER

    frac = steps / plan.steps
    first = min(steps - 1, math.floor(plan.record_from * frac))
    last = (plan.record_to if plan.record_to >= RECORD_FOREVER
            else max(first + 1, math.ceil(plan.record_to * frac)))
    short = dataclasses.replace(plan, steps=steps, record_from=first, record_to=last)
    step_m = case.system.speed * plan.dt
    run = dataclasses.replace(case.run, distance=steps * step_m, warmup=first * step_m,
                              dt=plan.dt)
    return dataclasses.replace(case, run=run), short


def timed_call(case, plan, seed: int, realisations: int, steps: int) -> tuple[float, float]:
    """``(wall, integration)`` seconds of one :func:`ensembles.chunks.run_case` of
    ``realisations`` realisations cut to ``steps`` steps (as one store chunk of the
    runner: no prediction); its warnings, about the short run, are dropped."""
    from ensembles.chunks import run_case

    short_case, short_plan = shortened(case, plan, steps)
    with warnings.catch_warnings():  # about the short window: not the case's own
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        res = run_case(short_case, seed, size=realisations, plan=short_plan,
                       realisations=range(realisations))
    return time.perf_counter() - t0, res.timing.get("integration", 0.0)


def setup_seconds(case, plan, seed: int, n: int) -> float:
    """Seconds per realisation of the set-up :func:`ensembles.chunks.run_case` times as
    ``sampling`` (profiles, defect inputs, static start), at the case's full travel, on
    ``n`` realisations."""
    from ensembles.sampling import ProfileSampler
    from taichi_rail import realisation_inputs

    model = plan.model
    sampler = ProfileSampler.for_case(case.psd, case.irregularity.terms, model.wheel_x,
                                      plan.steps * case.system.speed * plan.dt,
                                      case.irregularity.generator)
    t0 = time.perf_counter()
    profiles = sampler.sample(seed, case.index, range(n))
    profiles, support = realisation_inputs.draw(
        plan, case.system.track, seed, case.index, range(n), profiles, case.ensemble.size,
        case.run.warmup, case.run.distance)
    realisation_inputs.initial_state(model, profiles, support)
    return (time.perf_counter() - t0) / n


def predict_seconds(case, plan) -> float:
    """Seconds of the frequency-domain prediction the runner stores for ``case`` (0 where
    it has none: no PSD, or a fixed-mesh track)."""
    if case.psd is None or plan.lin is None:
        return 0.0
    from ensembles.runner import case_layout

    t0 = time.perf_counter()
    case_layout(case, plan=plan)
    return time.perf_counter() - t0


def measure(kind: Kind, case, plan, seed: int, target_s: float) -> Kind:
    """Fill in the timings of ``kind`` from its sampled ``case`` (module docstring)."""
    R = kind.realisations
    n0 = min(plan.steps, FIRST_STEPS)
    kind.first_steps = n0
    kind.first_call_s, _ = timed_call(case, plan, seed, R, n0)
    kind.warm_s, kind.integration_s = timed_call(case, plan, seed, R, n0)
    kind.steps = n0
    if kind.integration_s < target_s and n0 < plan.steps:
        n1 = min(plan.steps, math.ceil(n0 * target_s / max(kind.integration_s, 1e-3)))
        if n1 > 1.5 * n0:
            _, kind.integration_s = timed_call(case, plan, seed, R, n1)
            kind.steps = n1
    kind.rate = R * kind.steps / max(kind.integration_s, 1e-9)
    kind.setup_s = min(setup_seconds(case, plan, seed, min(R, SETUP_REALISATIONS))
                       for _ in range(2))
    kind.setup_travel = plan.steps * case.system.speed * plan.dt
    kind.predict_s = predict_seconds(case, plan)
    return kind


# ---------------------------------------------------------------------------- a campaign


def plan_all(campaign) -> tuple[list, float]:
    """Every case's plan and the seconds planning took."""
    from ensembles.case_plan import plan_case

    t0 = time.perf_counter()
    plans = [plan_case(case) for case in campaign.cases]
    return plans, time.perf_counter() - t0


def group(campaign, plans: list) -> tuple[list[Kind], list[int]]:
    """The kinds of the campaign's cases (first case of each) and each case's kind."""
    from ensembles.store import store_chunk

    chunk = store_chunk(campaign)
    kinds: dict[tuple, Kind] = {}
    kernels: dict[tuple, int] = {}
    of_case = []
    for case, plan in zip(campaign.cases, plans, strict=True):
        kkey = kernel_key(case, plan)
        R = launch_size(case, chunk)
        key = (kkey, plan.dt, R)
        if key not in kinds:
            kernel = kernels.setdefault(kkey, len(kernels))
            label = (f"{plan.track_model}, {vehicle_label(case.system)}, "
                     f"{plan.model.n_v}+{kkey[-1]} DOF, {contact_label(plan)}, "
                     f"{case.run.integrator}, dt {plan.dt:.3g} s, R {R}")
            kinds[key] = Kind(len(kinds), label, key, kernel, case.index, R)
        of_case.append(kinds[key].kind)
    return list(kinds.values()), of_case


def case_rows(campaign, plans: list, kinds: list[Kind], of_case: list[int]) -> list[dict]:
    """Per case: settings, realisation-steps and the extrapolated seconds by part."""
    rows = []
    for case, plan, k in zip(campaign.cases, plans, of_case, strict=True):
        kind, size = kinds[k], case.ensemble.size
        travel = plan.steps * case.system.speed * plan.dt
        setup = size * kind.setup_s * travel / kind.setup_travel if kind.setup_travel else 0.0
        rows.append({"index": case.index, "sweep": dict(case.sweep),
                     "integrator": case.run.integrator, "dt": plan.dt, "steps": plan.steps,
                     "size": size, "realisation_steps": plan.steps * size, "kind": k,
                     "rate": kind.rate, "integration_s": plan.steps * size / kind.rate,
                     "setup_s": setup, "predict_s": kind.predict_s if case.psd is not None
                     and plan.lin is not None else 0.0})
    return rows


def span(values: Iterable[float]) -> list[float]:
    """``[min, max]`` of ``values``."""
    v = list(values)
    return [min(v), max(v)]


def campaign_costs(path: Path, *, integrator: str | None = None, seed: int | None = None,
                   sample_size: int | None = None, sample_seconds: float = SAMPLE_SECONDS,
                   full_below: float = 0.0, arch: str = "auto",
                   threads: int | None = None) -> dict[str, Any]:
    """The cost row of the campaign at ``path`` with its per-kind and per-case rows
    (module docstring); ``seed``: the campaign's own if ``None``."""
    campaign = load(path, integrator)
    seed = campaign.seed if seed is None else seed
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plans, plan_s = plan_all(campaign)
        kinds, of_case = group(campaign, plans)
        for kind in kinds:
            if sample_size is not None:
                kind.realisations = min(kind.realisations, sample_size)
            pos = next(i for i, c in enumerate(campaign.cases) if c.index == kind.case)
            measure(kind, campaign.cases[pos], plans[pos], seed, sample_seconds)
    cases = case_rows(campaign, plans, kinds, of_case)
    first = {}
    for kind in kinds:
        first.setdefault(kind.kernel, kind.overhead())
    parts = {"planning_s": plan_s, "integration_s": sum(r["integration_s"] for r in cases),
             "setup_s": sum(r["setup_s"] for r in cases),
             "predict_s": sum(r["predict_s"] for r in cases),
             "first_call_overhead_s": sum(first.values())}
    row = {"campaign": campaign.name, "file": path.stem, "cases": len(cases),
           "realisations": span(r["size"] for r in cases),
           "integrators": sorted({r["integrator"] for r in cases}),
           "dt": span(r["dt"] for r in cases), "steps": span(r["steps"] for r in cases),
           "realisation_steps": sum(r["realisation_steps"] for r in cases),
           "rate": span(k.rate for k in kinds), "wall_s": sum(parts.values()),
           "wall": "extrapolated", "extrapolated_s": sum(parts.values()), "parts": parts,
           "first_call_overhead_s": parts["first_call_overhead_s"], "kernels": len(first),
           "kinds": [k.to_json() for k in kinds], "case_rows": cases}
    if 0 < row["extrapolated_s"] < full_below:
        with warnings.catch_warnings(record=True) as more:
            warnings.simplefilter("always")
            row["wall_s"], row["full_timing"] = run_full(campaign, arch, threads)
            row["wall"] = "measured"
        caught += more
    row["warnings"] = sorted({str(w.message) for w in caught})
    return row


def run_full(campaign, arch: str, threads: int | None) -> tuple[float, dict[str, float]]:
    """Wall seconds of :func:`ensembles.runner.run_campaign` of the whole campaign into a
    temporary store (deleted after), and its seconds per phase summed over the cases."""
    from ensembles.runner import run_campaign

    with tempfile.TemporaryDirectory(prefix="campaign_costs_") as tmp:
        t0 = time.perf_counter()
        result = run_campaign(campaign, out=Path(tmp) / "costs.zarr", arch=arch,
                              threads=threads)
        wall = time.perf_counter() - t0
    phases: dict[str, float] = {}
    for case in result["cases"]:
        for name, seconds in (case.get("timing") or {}).items():
            phases[name] = phases.get(name, 0.0) + float(seconds)
    return wall, phases


# ---------------------------------------------------------------------------- output


def hms(seconds: float) -> str:
    """``h:mm:ss`` (tenths of a second below a minute)."""
    if seconds < 60:
        return f"0:00:{seconds:04.1f}"
    s = round(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _range(lo_hi: Sequence[float], fmt: str) -> str:
    lo, hi = lo_hi
    return format(lo, fmt) if math.isclose(lo, hi, rel_tol=1e-9) else \
        f"{format(lo, fmt)} – {format(hi, fmt)}"


HEADER = ("| campaign | cases | realisations per case | integrator | dt [s] | steps per "
          "realisation | realisation-steps | realisation-steps/s | wall time | "
          "first-call overhead [s] |\n|---|---:|---:|---|---:|---:|---:|---:|---|---:|")


def table_row(row: dict[str, Any]) -> str:
    """One markdown table row of a campaign (``error`` rows name the error)."""
    if "error" in row:
        return f"| {row['file']} | fails: {row['error']} | | | | | | | | |"
    return (f"| {row['file']} | {row['cases']} | {_range(row['realisations'], 'd')} | "
            f"{', '.join(row['integrators'])} | {_range(row['dt'], '.3g')} | "
            f"{_range(row['steps'], 'd')} | {row['realisation_steps']:.3g} | "
            f"{_range(row['rate'], '.3g')} | {hms(row['wall_s'])} ({row['wall']}) | "
            f"{row['first_call_overhead_s']:.1f} |")


def markdown(result: dict[str, Any]) -> str:
    """The markdown table of a result (one row per campaign) and the machine line."""
    m = result["machine"]
    lines = [f"Machine: {m['cpus']} CPUs, taichi on {m['arch']} with threads = "
             f"{m['threads'] or 'default'}; integrator override: "
             f"{result['settings']['integrator'] or 'none'}; sample: "
             f"{result['settings']['sample_seconds']} s per kind.", "", HEADER]
    lines += [table_row(r) for r in result["campaigns"]]
    return "\n".join(lines) + "\n"


def compare(before: dict[str, Any], after: dict[str, Any]) -> str:
    """Two results side by side per campaign, with the ratio of wall times after/before."""
    b = {r["file"]: r for r in before["campaigns"] if "error" not in r}
    lines = ["| campaign | integrator before | integrator after | wall before | wall after "
             "| after / before | realisation-steps before | after | realisation-steps/s "
             "before | after |", "|---|---|---|---|---|---:|---:|---:|---:|---:|"]
    for r in after["campaigns"]:
        old = b.get(r["file"])
        if old is None or "error" in r:
            continue
        lines.append(f"| {r['file']} | {', '.join(old['integrators'])} | "
                     f"{', '.join(r['integrators'])} | {hms(old['wall_s'])} ({old['wall']}) | "
                     f"{hms(r['wall_s'])} ({r['wall']}) | {r['wall_s'] / old['wall_s']:.3g} | "
                     f"{old['realisation_steps']:.3g} | {r['realisation_steps']:.3g} | "
                     f"{_range(old['rate'], '.3g')} | {_range(r['rate'], '.3g')} |")
    return "\n".join(lines) + "\n"


def machine(arch: str, threads: int | None) -> dict[str, Any]:
    """The backend in force and the host: CPUs, threads, resolved architecture."""
    from taichi_rail import backend

    settings = backend.init(arch, threads)
    return {"cpus": os.cpu_count(), "threads": threads, "arch": settings.resolved,
            "python": platform.python_version(), "host": platform.node()}


def run(args: argparse.Namespace, paths: list[Path]) -> dict[str, Any]:
    """The row of every campaign in ``paths`` (one that fails records its error)."""
    from taichi_rail.errors import ModelError

    result = {"machine": machine(args.arch, args.threads),
              "settings": {"integrator": args.integrator, "seed": args.seed,
                           "sample_size": args.sample_size,
                           "sample_seconds": args.sample_seconds,
                           "full_below": args.full_below if args.full else 0.0},
              "campaigns": []}
    for path in paths:
        print(f"[costs] {path.stem}", file=sys.stderr, flush=True)
        try:
            row = campaign_costs(path, integrator=args.integrator, seed=args.seed,
                                 sample_size=args.sample_size,
                                 sample_seconds=args.sample_seconds,
                                 full_below=args.full_below if args.full else 0.0,
                                 arch=args.arch, threads=args.threads)
        except ModelError as exc:
            row = {"file": path.stem, "error": " ".join(str(exc).split())}
        for w in row.get("warnings", []):
            print(f"[costs] {path.stem}: warning: {w}", file=sys.stderr)
        result["campaigns"].append(row)
    return result


def parser() -> argparse.ArgumentParser:
    """The command line (module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks costs",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--campaigns", help="comma-separated file stems (default: all shipped)")
    ap.add_argument("--integrator", help="replace run.integrator of every case (one of "
                    f"{integrator_names()}, or what the campaign spec accepts)")
    ap.add_argument("--threads", type=int, help="CPU threads (taichi_rail.backend.init)")
    ap.add_argument("--arch", choices=("auto", "cpu", "cuda"), default="auto")
    ap.add_argument("--seed", type=int, help="campaign seed (default: each campaign's own)")
    ap.add_argument("--sample-size", type=int, help="cap on the realisations per sample call "
                    "(default: the production launch size)")
    ap.add_argument("--sample-seconds", type=float, default=SAMPLE_SECONDS,
                    help=f"target integration time [s] of a timed call ({SAMPLE_SECONDS})")
    ap.add_argument("--full", action="store_true", help="run campaigns whose extrapolated "
                    "time is below --full-below whole and report the measured time")
    ap.add_argument("--full-below", type=float, default=0.0, metavar="SECONDS",
                    help="threshold for --full [s] (default 0: never)")
    ap.add_argument("--json", metavar="FILE", help="write the result, per-case rows included")
    ap.add_argument("--markdown", metavar="FILE", help="write the table here, not to stdout")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"),
                    help="print two --json results side by side (runs nothing)")
    return ap


def check(ap: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """Refuse bad option values (``ap.error``: exit 2)."""
    cores = os.cpu_count() or 1
    if a.threads is not None and not 1 <= a.threads <= 4 * cores:
        ap.error(f"--threads {a.threads}: an integer in [1, {4 * cores}]")
    if a.sample_size is not None and a.sample_size < 1:
        ap.error("--sample-size: an integer >= 1")
    if not a.sample_seconds > 0 or a.full_below < 0:
        ap.error("--sample-seconds must be > 0 and --full-below >= 0")
    if a.full and a.full_below == 0:
        print("[costs] --full with --full-below 0 runs nothing whole", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring); returns the exit code (1 if a campaign failed)."""
    from taichi_rail.errors import ModelError

    ap = parser()
    a = ap.parse_args(argv)
    check(ap, a)
    if a.compare:
        before, after = (json.loads(Path(f).read_text(encoding="utf-8")) for f in a.compare)
        print(compare(before, after), end="")
        return 0
    try:
        paths = campaign_paths(a.campaigns.split(",") if a.campaigns else None)
        if a.integrator is not None and paths:
            load(paths[0], a.integrator)  # an unknown name: refused before anything runs
    except (ValueError, ModelError) as exc:
        ap.error(" ".join(str(exc).split()))
    result = run(a, paths)
    text = markdown(result)
    if a.markdown:
        Path(a.markdown).write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1, allow_nan=False) + "\n",
                                encoding="utf-8")
    return 1 if any("error" in r for r in result["campaigns"]) else 0


if __name__ == "__main__":
    raise SystemExit(main())
