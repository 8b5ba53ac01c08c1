"""A fixed hung sleeper that no wheel comes near while recording is refused when the case is
planned (``FEDiscreteTrack.HUNG_REACH_BAYS``): before, sleepers 0 and 69 of the default
track ran and gave the defect-free result to 2e-7."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ensembles as tr
from ensembles.case_plan import plan_case
from ensembles.cli import main
from taichi_rail.errors import ModelError
from taichi_rail.tracks import FEDiscreteTrack

CAMPAIGN = Path(__file__).resolve().parents[2] / "ensembles" / "campaigns" / \
    "ch6_hung_sleeper.toml"


def _text(sleepers: list[int]) -> str:
    text = CAMPAIGN.read_text()
    return text.replace('"defect.sleepers" = [[35], [35, 36]]',
                        f'"defect.sleepers" = [{sleepers}]')


@pytest.mark.parametrize("sleepers", [[0], [69], [19], [50], [35, 50]])
def test_far_sleepers_are_refused_when_planned(sleepers):
    """The shipped campaign's recording window passes sleepers 25 … 44; 5 bays either side
    are allowed (20 … 49)."""
    with pytest.raises(ModelError) as err:
        plan_case(tr.load_campaign(_text(sleepers)).cases[0])
    assert err.value.key == "defect.sleepers"
    assert "[20, 49]" in str(err.value)


@pytest.mark.parametrize("sleepers", [[20], [35], [49], [35, 36]])
def test_near_sleepers_plan(sleepers):
    plan_case(tr.load_campaign(_text(sleepers)).cases[0])


def test_cli_exits_2_with_one_line(tmp_path, capsys):
    path = tmp_path / "far.toml"
    path.write_text(_text([0]))
    code = main(["run", str(path), "--out", str(tmp_path / "s.zarr")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "defect.sleepers" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "s.zarr").exists()


def test_reach_is_where_a_hung_sleeper_stops_mattering():
    """The bound's reason, on the default track: the static deflection under a wheel over
    sleeper 35 changes by more than 1e-4 of itself when a sleeper up to 5 bays away is hung
    (3.2e-4 at 5), and by less than 1e-4 from 6 bays on (2.3e-5, 2.1e-7 at 6, 7). Static
    solves, 1e-9 of the deflection."""
    track = FEDiscreteTrack()
    assert track.HUNG_REACH_BAYS == 5
    x = track.bay * (0.5 + 35)
    base = track.static_response(x, 1.0).deflection_at_loads[0]

    def change(d: int) -> float:
        scale = np.ones(track.n_sleepers)
        scale[35 + d] = 0.0
        w = track.static_response(x, 1.0, ballast_scale=scale).deflection_at_loads[0]
        return abs(w / base - 1.0)

    assert change(5) > 1e-4
    assert change(6) < 1e-4 and change(7) < 1e-4
