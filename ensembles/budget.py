"""The resources a campaign asks for, estimated before anything is allocated, and the
budget beyond which a run is refused unless the user says so (``--allow-large``).

Per case, from its plan: the realisation-steps ``R x steps``; the memory of one chunk of
realisations in flight (profile grid ``chunk x n_points``, the state and its pack copies,
the kept time histories). The campaign is refused when its realisation-steps exceed
:data:`STEP_BUDGET` or a chunk's memory exceeds :data:`CHUNK_MEMORY_BUDGET`; the message gives
the estimate and the key to change. A realisation-step costs 2e-8 s (the flat wagon) to
3e-6 s (class-181 on the track on the bridge) on one of our 2 cores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from taichi_rail.errors import ModelError

from .sampling import sampler_for_case

if TYPE_CHECKING:
    from .case import Case
    from .case_plan import CasePlan

STEP_BUDGET = 1.0e12
"""Largest number of realisation-steps a campaign may ask for (50 times the thesis's own
Chapter 5 campaign, 1.5e10, which takes about 20 h on 2 cores with explicit RK4)."""
CHUNK_MEMORY_BUDGET = 8 * 2**30
"""Largest estimated memory [bytes] of one chunk of realisations in flight (a third of the
project's 24 GiB machines)."""
STORE_CHUNK_BUDGET = 20_000
"""Most store chunks a campaign may write (each is a handful of files and a digest, written
whole): ``--size 1e6`` of quickstart meant 125 000 chunks, about 1.75 million files over
3.5 h for 1.5 s of compute. The shipped campaigns write at most 44 at their own sizes,
1800 for ch6_dipped_joint at 100 realisations per case (store chunk 1)."""
FILES_PER_CHUNK = 14
"""Files a store chunk writes, about (its per-realisation arrays' chunk files)."""
STATE_COPIES = 12
"""Per-realisation state vectors held during a chunk (y, v, a_prev, RK4 stages, packs)."""


class BudgetError(ModelError):
    """A campaign asks for more than the budget; the message gives the estimate."""


VEHICLE_DOF_BUDGET = 400
"""Most vehicle DOFs a case may have (40 vehicles of 10 DOFs, such as a class 181 or a
Mark 3 coach; ch7_case_study's train has 50). Planning (the stability bound's eigenvalues)
and the frequency-domain prediction grow as the cube of them: 100 loco-2dof (200 DOFs)
planned in 4.1 s and predicted in 28 s on 2 busy cores, and 1000 of them (2000 DOFs,
``[[train]] count``'s largest) drove ``predict`` to 23.5 GB before the OOM killer ended it
(the matrices are now built in batches, :data:`analysis.frequency.FRF_BATCH_BYTES`, but the
time remains): such a case is refused before anything is planned, with an estimate."""

PREDICT_SECONDS_AT_200_DOFS = 28.0
"""The measured prediction time [s] at 200 vehicle DOFs (see :data:`VEHICLE_DOF_BUDGET`),
scaled by the cube of the DOFs for the estimate of a refusal."""


def check_model_size(campaign) -> None:
    """Raise :class:`BudgetError` for a case whose train has more than
    :data:`VEHICLE_DOF_BUDGET` vehicle DOFs (before any planning: it is what takes the
    time)."""
    for case in campaign.cases:
        n = int(getattr(case.system.train, "n_dof", 0))  # moving forces have none
        if n > VEHICLE_DOF_BUDGET:
            minutes = PREDICT_SECONDS_AT_200_DOFS * (n / 200.0) ** 3 / 60.0
            raise BudgetError(
                "train", f"{n} vehicle DOFs",
                f"at most {VEHICLE_DOF_BUDGET} vehicle DOFs per case: case {case.index}'s "
                f"train has {n}, and planning and the prediction grow as their cube (about "
                f"{minutes:.3g} min of prediction here, from {PREDICT_SECONDS_AT_200_DOFS:g} s "
                "measured at 200 DOFs on 2 cores); fewer vehicles, or pass --allow-large")


@dataclass(frozen=True)
class Estimate:
    """What one case asks for: ``realisation_steps`` [-], ``chunk_bytes`` [bytes]."""

    realisation_steps: float
    chunk_bytes: float


def estimate(case: Case, plan: CasePlan, size: int) -> Estimate:
    """The :class:`Estimate` of ``case`` with its plan and ``size`` realisations."""
    model = plan.model
    chunk = min(size, case.ensemble.chunk)
    travel = plan.steps * case.system.speed * plan.dt
    # the case's own terms: the FFT grid step (hence n_points) depends on them
    sampler = sampler_for_case(case, model.wheel_x, travel)
    n = model.n_v + model.n_t
    hist = min(case.record.histories, size) * (plan.steps // case.record.every) * model.n_w
    per = 8.0 * (sampler.n_points + STATE_COPIES * n)
    return Estimate(float(size) * plan.steps, chunk * per + 8.0 * hist)


def check_budget(campaign, plans: dict, size: int | None = None) -> None:
    """Raise :class:`BudgetError` if the campaign exceeds the budget (module docstring)."""
    total = 0.0
    for pos, case in enumerate(campaign.cases):
        n = case.ensemble.size if size is None else int(size)
        e = estimate(case, plans[pos], n)
        total += e.realisation_steps
        if e.chunk_bytes > CHUNK_MEMORY_BUDGET:
            raise BudgetError("ensemble.chunk", case.ensemble.chunk,
                              f"a chunk within {CHUNK_MEMORY_BUDGET / 2**30:.0f} GiB: case "
                              f"{case.index} needs about {e.chunk_bytes / 2**30:.3g} GiB per "
                              "chunk (profile grid, state, kept histories); lower "
                              "ensemble.chunk, record.histories or run.distance, or pass "
                              "--allow-large")
    from .store import store_chunk

    chunk = store_chunk(campaign)
    chunks = sum(math.ceil((case.ensemble.size if size is None else int(size)) / chunk)
                 for case in campaign.cases)
    over = None
    if chunks > STORE_CHUNK_BUDGET:
        over = (f"at most {STORE_CHUNK_BUDGET} store chunks per campaign: this one writes "
                f"{chunks} ({chunk} realisations each, the smallest ensemble.chunk; about "
                f"{chunks * FILES_PER_CHUNK:.3g} files); raise ensemble.chunk, lower "
                "ensemble.size, or pass --allow-large")
    elif total > STEP_BUDGET:
        over = (f"at most {STEP_BUDGET:.0e} realisation-steps per campaign: this one asks "
                f"for {total:.3g} (realisations x steps; the step is {_dt_hint(plans)}); "
                "lower ensemble.size, run.distance or a user run.dt, or pass --allow-large")
    if over is not None:
        raise BudgetError("ensemble.size", size if size is not None else "campaign", over)


def _dt_hint(plans: dict) -> str:
    dts = [p.dt for p in plans.values()]
    return f"{min(dts):.3g} s" if math.isclose(min(dts), max(dts)) else \
        f"{min(dts):.3g}-{max(dts):.3g} s"
