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
STATE_COPIES = 12
"""Per-realisation state vectors held during a chunk (y, v, a_prev, RK4 stages, packs)."""


class BudgetError(ModelError):
    """A campaign asks for more than the budget; the message gives the estimate."""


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
    if total > STEP_BUDGET:
        raise BudgetError("ensemble.size", size if size is not None else "campaign",
                          f"at most {STEP_BUDGET:.0e} realisation-steps per campaign: this "
                          f"one asks for {total:.3g} (realisations x steps; the step is "
                          f"{_dt_hint(plans)}); lower ensemble.size, run.distance "
                          "or a user run.dt, or pass --allow-large")


def _dt_hint(plans: dict) -> str:
    dts = [p.dt for p in plans.values()]
    return f"{min(dts):.3g} s" if math.isclose(min(dts), max(dts)) else \
        f"{min(dts):.3g}-{max(dts):.3g} s"
