"""The time domain's own sleeper passing, so a run on a discretely supported track can be
checked against the frequency domain like the other tracks (docs/model.md §8).

On ``fe-discrete`` the contact force of a rough run is ``P_det + P_rand``: the deterministic
response to the passing sleepers (periodic, the same in every realisation) plus the response
to the profile. The prediction gives the two apart (``sigma_P_random``,
``sleeper_passing_rms``); the Monte Carlo's pooled σ_P is their sum in quadrature, known so
well (the deterministic part has no sampling error) that a z on it measures the first-order
harmonic model's error, not sampling. So a run whose prediction has a sleeper-passing part
also integrates one **smooth** realisation of the same case (no profile; same supports,
time step and steps) and stores its mean square ``ms_det`` per wheel. With linear Hertz and
no loss of contact ``E[ms_r] = ms_det + σ_random²`` exactly (the cross term has zero mean);
with nonlinear Hertz it holds to first order. The random part of the Monte Carlo is then
``mean(ms_r) − ms_det`` with the standard error of ``mean(ms_r)``
(:func:`ensembles.case_stats.pooled_std` with ``less = ms_det``), and z compares it with
``sigma_P_random``.

Not done (``None``) for cases with defects or random supports (their deterministic part is
not the nominal track's and differs between realisations) or when the smooth twin's plan
differs in step or length. With ``start_offset = "uniform"`` the twin runs at realisation
0's offset: the sleeper passing's mean square over a recording window of many bays does not
depend on where in the bay it starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .case import Case
    from .case_plan import CasePlan


def wants_smooth_twin(case: Case, predicted: list[dict] | None) -> bool:
    """Whether a case's run should integrate its smooth twin: its prediction has a
    sleeper-passing part (there is none with defects or random supports,
    :func:`ensembles.prediction.predict_case`)."""
    return bool(predicted) and any("sleeper_passing_rms" in w for w in predicted)


def smooth_twin_rms(case: Case, plan: CasePlan, seed: int, run_case: Callable
                    ) -> list[float] | None:
    """RMS of ``P - P_s`` [N] per wheel over the recording window of the smooth twin of
    ``case`` (one realisation, no profile, the rough plan's ``dt``), run by ``run_case``
    (:func:`ensembles.chunks.run_case`), or ``None`` if its plan differs from ``plan`` in
    step or step count or it is flagged unstable."""
    from .case_plan import plan_case

    smooth = dataclasses.replace(
        case, psd=None, measured=None, run=dataclasses.replace(case.run, dt=plan.dt),
        ensemble=dataclasses.replace(case.ensemble, size=1, chunk=1),
        record=dataclasses.replace(case.record, histories=0))
    smooth_plan = plan_case(smooth)
    if smooth_plan.dt != plan.dt or smooth_plan.steps != plan.steps:
        return None
    res = run_case(smooth, seed, size=1, plan=smooth_plan, realisations=range(1))
    if res.unstable.any():
        return None
    return [float(v) for v in res.summaries["rms"][0]]
