"""``python -m benchmarks costs`` (:mod:`benchmarks.campaign_costs`): the planning and
extrapolation path on the quickstart campaign with a tiny sample (a few seconds), the
integrator override and the shortened sample plan. No timing is asserted."""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import campaign_costs as cc
from ensembles.case_plan import plan_case
from ensembles.spec import load_campaign
from taichi_rail import backend
from taichi_rail.errors import ModelError

QUICKSTART = cc.CAMPAIGN_DIR / "quickstart.toml"


@pytest.fixture(scope="module")
def row() -> dict:
    backend.init("cpu")
    return cc.campaign_costs(QUICKSTART, sample_size=16, sample_seconds=0.05)


def test_row_is_consistent_with_the_plans(row):
    campaign = load_campaign(QUICKSTART)
    plans = [plan_case(case) for case in campaign.cases]
    total = sum(p.steps * c.ensemble.size for p, c in zip(plans, campaign.cases, strict=True))
    assert row["realisation_steps"] == total
    assert row["cases"] == len(campaign.cases) == len(row["case_rows"])
    assert row["steps"] == [min(p.steps for p in plans), max(p.steps for p in plans)]
    assert row["rate"][0] > 0 and row["wall"] == "extrapolated"
    assert math.isclose(row["wall_s"], sum(row["parts"].values()))
    for case in row["case_rows"]:
        assert math.isclose(case["integration_s"], case["realisation_steps"] / case["rate"])
    kind = row["kinds"][0]
    assert kind["realisations"] == 16 and 0 < kind["steps"] <= plans[0].steps
    json.dumps(row, allow_nan=False)


def test_table_has_the_campaign_row(row):
    result = {"machine": {"cpus": 2, "threads": None, "arch": "x64"},
              "settings": {"integrator": None, "sample_seconds": 0.05},
              "campaigns": [row]}
    lines = cc.markdown(result).splitlines()
    mine = [line for line in lines if line.startswith("| quickstart |")]
    assert len(mine) == 1
    cells = [c.strip() for c in mine[0].strip("|").split("|")]
    assert cells[1:4] == ["1", "2048", "rk4"]
    assert cells[6] == f"{row['realisation_steps']:.3g}" and "(extrapolated)" in cells[8]
    compared = cc.compare(result, result)
    assert "| quickstart |" in compared and "| 1 |" in compared


def test_integrator_override_and_short_plan():
    case = load_campaign(QUICKSTART).cases[0]
    for name in cc.integrator_names():
        assert cc.with_integrator(case, name).run.integrator == name
    with pytest.raises(ModelError):
        cc.with_integrator(case, "euler-forward")
    plan = plan_case(case)
    short_case, short = cc.shortened(case, plan, 500)
    assert short.steps == 500 and short.dt == plan.dt and short.model is plan.model
    assert 0 <= short_case.run.warmup < short_case.run.distance
    again = plan_case(short_case)  # the spec's own rules give the same dt and steps
    assert again.dt == plan.dt and again.steps == 500


def test_hms():
    assert cc.hms(7.34) == "0:00:07.3" and cc.hms(3725) == "1:02:05"
