"""Monte Carlo maxima over 100 m against the order statistics of App. A.

The flat wagon of Table 4.2 on discrete masses (linearised Hertz, fra-fryba class 4,
40 m/s): 2000 realisations, each recorded over exactly 100 m after a 400 m warm-up. The
fraction of realisations whose maximum contact force exceeds ``static + a`` is compared with
``F_1 = 1 - (1 - P(a/σ))^N`` (eq A.5 with eq 3.20) for two peak counts:

* Rice's ``N = floor(sqrt(m4/m2) L / 2π)`` (Ω in rad/m): within 0.07 absolute at every level
  (the order-statistics model treats the peaks as independent and rounds N down, so it is a
  few standard errors off at the middle levels; 0.07 covers that and the binomial error
  ≤ 0.011);
* the thesis's ``N = floor(sqrt(m4/m2) L)`` (eq 3.19, 2π times more peaks): off by more than
  0.3 at the middle level of each wheel — the Monte Carlo refutes it.
"""

import warnings

import numpy as np
import pytest

from analysis.frequency import predict
from analysis.peaks import first_peak_exceedance
from ensembles.runner import run_case
from ensembles.spec import load_campaign

CAMPAIGN = """
[campaign]
name = "peaks-100m"
seed = 11
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[contact]
model = "hertz-linear"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = 500.0
warmup = 400.0
[ensemble]
size = 2000
chunk = 500
"""


@pytest.fixture(scope="module")
def maxima():
    camp = load_campaign(CAMPAIGN)
    case = camp.cases[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 100 m window is short by design
        res = run_case(case, camp.seed)
    return res, predict(case.system, case.psd)


@pytest.mark.parametrize(("wheel", "levels", "middle"), [
    (0, (1000.0, 1500.0, 2000.0, 2500.0), 1500.0),
    (1, (1000.0, 1500.0, 2000.0, 2500.0, 3000.0), 2000.0)])
def test_maxima_follow_rice_peak_count(maxima, wheel, levels, middle):
    res, pred = maxima
    w = pred.wheels[wheel]
    excess = res.summaries["max"][:, wheel] - res.static[wheel]
    n_rice = int(np.floor(w.peaks_per_m_rice * 100.0))
    n_thesis = int(np.floor(w.peaks_per_m * 100.0))
    for a in levels:
        mc = float(np.mean(excess > a))
        rice = first_peak_exceedance(a / w.std, w.bandwidth, n_rice)
        assert abs(mc - rice) < 0.07, (a, mc, rice)
    mc = float(np.mean(excess > middle))
    thesis = first_peak_exceedance(middle / w.std, w.bandwidth, n_thesis)
    assert thesis - mc > 0.3
