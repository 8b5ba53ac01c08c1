"""The Monte Carlo on fe-discrete against the bay-averaged prediction (docs/model.md §8,
:mod:`ensembles.discrete_check`): a small CI version of
``scripts/check_fe_discrete_prediction.py``.

bogie-ch6, linearised Hertz, fra-fryba class 4, moving window. The random part is compared
like with like: the rough runs' mean square minus the smooth run's (the same steps, so the
deterministic sleeper-passing response cancels exactly in expectation) against
``sigma_P_random²``, with z from the realisations' own scatter. With 8 realisations z is
Student-t with 7 degrees of freedom: |t| >= 3.5 has probability 1 %; a bias of 30 % in the
variance gives z ≈ 3 here. The seed is fixed, so the test is deterministic.
"""

from __future__ import annotations

import pytest

from ensembles.discrete_check import check_speed

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_random_part_and_sleeper_passing_against_the_prediction():
    """40 m/s, 8 realisations of 100 m after a 10 s warm-up: |z_random| < 3.5 per wheel; the
    time domain's sleeper-passing RMS within 1 % of the prediction, the exact periodic
    steady state (measured -0.08 % front, -0.11 % rear with 400 m; the first-order model it
    replaced was 3 and 15 % off, the rear wheel riding in the front wheel's track waves;
    docs/model.md §8). 1 %: the time step moves the time domain by up to 0.04 %, its 42 m
    window with free ends by about 0.1 %."""
    row = check_speed(40.0, 8, 100.0)
    assert row["realisations"] == 8
    for w in row["wheels"]:
        assert abs(w["z_random"]) < 3.5, w
        assert abs(w["sleeper_passing_rel"]) < 0.01, w
        assert w["mc_random_std"] > 0.5 * w["predicted_random_std"], w


FE_ROUGH = """
[campaign]
name = "fe-rough"
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
[contact]
model = "hertz-linear"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = 11.0
warmup = 7.0
[ensemble]
size = 2
[record]
histories = 1
"""


def test_run_and_report_carry_the_fe_discrete_prediction(tmp_path):
    """A Monte Carlo on fe-discrete stores the prediction (random ⊕ sleeper passing), the
    run's JSON has it per wheel, and the report tables it with the decomposition and draws
    the predicted PSD over the kept histories'."""
    from ensembles.reporting import write_report
    from ensembles.runner import run_campaign
    from ensembles.spec import load_campaign

    out = run_campaign(load_campaign(FE_ROUGH), out=tmp_path / "s.zarr")
    for w in out["cases"][0]["wheels"]:
        p = w["predicted"]
        assert p["std"] == pytest.approx((p["m0"] + p["sleeper_passing_rms"] ** 2) ** 0.5)
        # the time domain's sleeper passing apart (ensembles.sleeper_passing): the smooth
        # twin's RMS against the prediction (the 11 m window here holds 7 bays and 4 m of
        # warm-up leave the start transient in it: 5 %, not the 1 % of the test above;
        # the random part's size is not checked here either, the test above does that)
        sp, r = w["sleeper_passing_rms"], w["std_random"]
        assert sp == pytest.approx(p["sleeper_passing_rms"], rel=0.05)
        assert r["ci95"][0] <= r["estimate"] <= r["ci95"][1]
    text = write_report(tmp_path / "s.zarr", tmp_path / "rep").read_text()
    assert "σ_P predicted = random part (bay-averaged) ⊕ sleeper passing" in text
    assert "The rows compare the random part" in text and "(random part)" in text
    assert (tmp_path / "rep" / "case000_psd.png").stat().st_size > 5000


def test_cli_run_with_threads_on_fe_discrete(tmp_path):
    """A new store's layouts integrate the smooth twins: the backend must be initialised
    with the run's own ``--threads`` first (in a fresh process, as a user runs it)."""
    import json
    import subprocess
    import sys

    path = tmp_path / "c.toml"
    path.write_text(FE_ROUGH.replace("[record]\nhistories = 1", "[record]\nhistories = 0"))
    proc = subprocess.run([sys.executable, "-m", "ensembles.cli", "run", str(path), "--out",
                           str(tmp_path / "s.zarr"), "--threads", "1", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    wheels = json.loads(proc.stdout)["cases"][0]["wheels"]
    assert all(w["sleeper_passing_rms"] > 0 for w in wheels)
