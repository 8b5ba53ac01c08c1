"""Every shipped fixed-mesh campaign (thesis Ch. 6 and 7) can run: each case plans (model,
stable dt, recording window within the rail, defects on a track that takes them) without
running anything. (The co-moving campaigns are run or predicted elsewhere.)"""

from pathlib import Path

import pytest

from ensembles.case_plan import plan_case
from ensembles.spec import load_campaign

CAMPAIGNS = Path(__file__).resolve().parents[2] / "ensembles" / "campaigns"


@pytest.mark.parametrize("name", sorted(p.name for p in CAMPAIGNS.glob("ch[67]_*.toml")))
def test_every_shipped_campaign_plans(name):
    for case in load_campaign(CAMPAIGNS / name).cases:
        plan = plan_case(case)
        assert plan.steps > plan.record_from >= 0
        assert plan.dt > 0
