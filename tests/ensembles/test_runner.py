"""Monte Carlo runner: agreement with the frequency domain, reproducibility, store, JSON."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ensembles import runner
from ensembles.case_plan import HERTZ_FACTOR_CAP, plan_case
from ensembles.sampling import ProfileSampler, realisation_rng
from ensembles.spec import load_campaign
from ensembles.store import open_store
from taichi_rail import make_psd, reference
from taichi_rail.errors import ModelError

ROOT = Path(__file__).resolve().parents[2]

# most runs here record less than the 628 m longest wavelength on purpose (cost); the warning
# itself is checked in test_json_and_store_follow_the_contract
pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")


def campaign_text(*, name="t", speed="40.0", size=64, chunk=32, distance=400.0, warmup=200.0,
                  contact="hertz", extra=""):
    return f"""
[campaign]
name = "{name}"
seed = 7
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[contact]
model = "{contact}"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = {speed}
distance = {distance}
warmup = {warmup}
[ensemble]
size = {size}
chunk = {chunk}
[analysis]
exceedance = {{ above_static = 3000.0, distance = 100.0 }}
{extra}
"""


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def _z_scores(ds, case, predicted_m0):
    """z of the mean per-realisation mean square about P_s against the predicted m0."""
    ms = ds["std"].sel(case=case).values ** 2  # (R, n_w)
    ok = ~ds["unstable"].sel(case=case).values
    ms = ms[ok]
    return (ms.mean(axis=0) - predicted_m0) / (ms.std(axis=0, ddof=1) / math.sqrt(len(ms)))


def test_pooled_std_matches_the_frequency_domain(tmp_path):
    """Linearised Hertz, flat wagon on discrete masses, fra-fryba class 4, 1000 realisations
    over 1000 m after a 200 m warm-up, at 20, 40 and 60 m/s: the pooled sigma_P of each wheel
    against the prediction of the same matrices, |z| < 3.

    The estimator is the mean of the per-realisation mean squares about the static load:
    unbiased for sigma_P² whatever the window length (the profile has zero mean and the
    force is linear in it), whereas the sample variance about a realisation's own mean would
    be biased low by the wavelengths up to 628 m that a 1000 m window cannot average out.
    """
    text = campaign_text(name="mc", size=1000, chunk=256, distance=1200.0, warmup=200.0,
                         contact="hertz-linear",
                         extra='[sweep]\n"run.speed" = [20.0, 40.0, 60.0]\n')
    out = runner.run_campaign(load_campaign(text), out=tmp_path / "mc.zarr", arch="cpu")
    ds = open_store(tmp_path / "mc.zarr")
    for case in out["cases"]:
        m0 = np.array([w["predicted"]["m0"] for w in case["wheels"]])
        z = _z_scores(ds, case["index"], m0)
        print(case["sweep"], [w["std"]["estimate"] for w in case["wheels"]],
              np.sqrt(m0), z)
        assert case["unstable"] == 0 and case["realisations"] == 1000
        assert np.all(np.abs(z) < 3.0), (case["sweep"], z)
        for w, zw in zip(case["wheels"], z, strict=True):
            lo, hi = w["std"]["ci95"]
            assert lo < w["std"]["estimate"] < hi
            # the CI agrees with the z-score: inside it iff |z| < 1.96 (up to the sqrt map)
            inside = lo <= w["predicted"]["std"] <= hi
            assert inside == (abs(zw) < 1.96) or abs(abs(zw) - 1.96) < 0.05


def test_pooled_std_matches_the_frequency_domain_with_zhai(tmp_path):
    """The same check at 40 m/s with Zhai's method (second order, one force evaluation)."""
    text = campaign_text(name="mcz", size=1000, chunk=256, distance=1200.0, warmup=200.0,
                         contact="hertz-linear").replace(
        "warmup = 200.0", 'warmup = 200.0\nintegrator = "zhai"')
    out = runner.run_campaign(load_campaign(text), out=tmp_path / "mcz.zarr", arch="cpu")
    case = out["cases"][0]
    m0 = np.array([w["predicted"]["m0"] for w in case["wheels"]])
    z = _z_scores(open_store(tmp_path / "mcz.zarr"), 0, m0)
    assert np.all(np.abs(z) < 3.0), z


def test_smooth_track_run_stays_at_the_static_load(tmp_path):
    text = campaign_text(size=3, chunk=2, distance=200.0, warmup=50.0).replace(
        'psd = "fra-fryba"\ntrack_class = 4', 'psd = "none"')
    out = runner.run_campaign(load_campaign(text), out=tmp_path / "smooth.zarr", arch="cpu",
                              progress=True)  # the tqdm bar path (stderr)
    for w in out["cases"][0]["wheels"]:
        assert "predicted" not in w
        # rel 1e-9 as in the kernel test: no start transient, no drift
        assert w["std"]["estimate"] < 1e-9 * w["static"]
        assert w["max"]["max"] == pytest.approx(w["static"], rel=1e-9)
        assert w["min"]["min"] == pytest.approx(w["static"], rel=1e-9)


def _stored_numbers(path):
    ds = open_store(path)
    return {name: ds[name].values for name in ("std", "mean", "max", "min",
                                                 "loss_of_contact_time", "upcrossings",
                                                 "unstable", "history_force")}


def test_results_do_not_depend_on_chunk_size_or_threads(tmp_path):
    base = dict(size=40, distance=300.0, warmup=100.0, extra="[record]\nhistories = 3\n"
                "every = 50\n")
    runner.run_campaign(load_campaign(campaign_text(chunk=32, **base)),
                        out=tmp_path / "a.zarr", arch="cpu")
    runner.run_campaign(load_campaign(campaign_text(chunk=7, **base)),
                        out=tmp_path / "b.zarr", arch="cpu")
    # another thread count needs another process (Taichi initialises once per process)
    script = (f"from ensembles.spec import load_campaign; from ensembles.runner import "
              f"run_campaign; run_campaign(load_campaign({campaign_text(chunk=256, **base)!r}),"
              f" out={str(tmp_path / 'c.zarr')!r}, arch='cpu', threads=1)")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", script], check=True, cwd=ROOT, capture_output=True,
                   env=env)
    a, b, c = (_stored_numbers(tmp_path / f"{k}.zarr") for k in "abc")
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
        assert np.array_equal(a[name], c[name], equal_nan=True), name
    assert np.isfinite(a["history_force"]).all() and a["history_force"].shape[1] == 3


def test_json_and_store_follow_the_contract(tmp_path):
    text = campaign_text(size=20, chunk=8, distance=300.0, warmup=100.0,
                         extra='[sweep]\n"run.speed" = [30.0, 40.0]\n')
    camp = load_campaign(text)
    calls = []
    with pytest.warns(UserWarning, match="recording window 200 m is shorter"):
        out = runner.run_campaign(camp, out=tmp_path / "s.zarr", arch="cpu",
                                  progress=lambda c, d, t: calls.append((c, d, t)))
    json.dumps(out)
    assert out["campaign"] == "t" and out["store"] == str(tmp_path / "s.zarr")
    assert [c["sweep"] for c in out["cases"]] == [{"run.speed": 30.0}, {"run.speed": 40.0}]
    for case in out["cases"]:
        assert case["realisations"] == 20 and case["unstable"] == 0
        assert set(case["outputs"]) == {"contact_force_peak"}
        for w in case["wheels"]:
            assert set(w) >= {"wheel", "static", "std", "max", "min",
                              "loss_of_contact_fraction", "predicted"}
            assert set(w["max"]) == {"mean", "q05", "q50", "q95", "max"}
            assert set(w["min"]) == {"mean", "q05", "q50", "q95", "min"}
            assert w["min"]["min"] < w["static"] < w["max"]["max"]
            assert "p_first_peak_exceeds" in w["predicted"]
    table = runner.format_result(out).splitlines()
    assert len(table) == 2 + 2 * 2 and "sigma_P [N]" in table[1]
    assert f"{out['cases'][1]['wheels'][1]['std']['estimate']:.1f}" in table[-1]
    # progress reaches the total of each case
    for c in (0, 1):
        last = [x for x in calls if x[0] == c][-1]
        assert last[1] == last[2]
    ds = open_store(tmp_path / "s.zarr")
    assert dict(ds.sizes) | {"history": 0, "sample": 0} == {
        "case": 2, "realisation": 20, "wheel": 2, "history": 0, "sample": 0}
    np.testing.assert_array_equal(ds["run.speed"].values, [30.0, 40.0])
    assert ds.attrs["campaign_text"] == text and ds.attrs["seed"] == 7
    assert ds.attrs["version"]
    # JSON statistics are those of the stored per-realisation numbers
    std = ds["std"].sel(case=1).values
    assert out["cases"][1]["wheels"][0]["std"]["estimate"] == pytest.approx(
        math.sqrt(np.mean(std[:, 0] ** 2)), rel=1e-12)
    assert out["cases"][1]["outputs"]["contact_force_peak"]["max"] == pytest.approx(
        float(ds["contact_force_peak"].sel(case=1).max()))


def test_unstable_realisations_are_flagged_and_excluded(tmp_path):
    """A realisation whose state goes non-finite, or whose force runs away (finite but beyond
    100 P_s), is counted and left out of every statistic."""
    case = load_campaign(campaign_text(size=6, chunk=4, distance=60.0, warmup=20.0)).cases[0]

    def poisoned(model, integ, state, records, profiles, *, steps, dt):
        reference.advance(model, integ, state, records, profiles, steps=steps, dt=dt)
        if state.step >= steps and state.y.shape[0] == 4:  # first chunk: realisation 1
            state.y[1, 0] = np.nan
            records.stats[1, :, 2] = np.inf
            records.stats[3, 1, 3] = 200.0 * model.static_loads[1]

    res = runner.run_case(case, 7, advance=poisoned)
    assert res.unstable.tolist() == [False, True, False, True, False, False]
    j = runner.case_json(res)
    assert j["unstable"] == 2 and j["realisations"] == 4
    ok = np.delete(res.summaries["rms"][:, 0], [1, 3])
    assert j["wheels"][0]["std"]["estimate"] == pytest.approx(np.sqrt(np.mean(ok**2)))
    assert all(math.isfinite(w["std"]["estimate"]) for w in j["wheels"])
    assert j["wheels"][1]["max"]["max"] < 2.0 * res.static[1]


def test_user_dt_above_the_bound_is_refused(tmp_path):
    text = campaign_text(extra="").replace("warmup = 200.0", "warmup = 200.0\ndt = 0.01")
    with pytest.raises(ModelError) as err:
        runner.run_campaign(load_campaign(text), out=tmp_path / "x.zarr", arch="cpu")
    assert err.value.key == "run.dt" and "stability bound" in str(err.value)
    assert not (tmp_path / "x.zarr").exists()


def _zhai_case(dt, *, speed="40.0", psd_class=4, size=16):
    text = campaign_text(size=size, chunk=size, distance=200.0, warmup=50.0, speed=speed)
    text = text.replace("warmup = 50.0", f"warmup = 50.0\nintegrator = \"zhai\"\ndt = {dt}")
    return load_campaign(text.replace("track_class = 4", f"track_class = {psd_class}")).cases[0]


def test_zhai_steps_the_undamped_bound_accepted_are_refused():
    """Zhai at dt = 4.0e-4 s on this wagon was accepted (84 % of the undamped
    bound) and gave sigma_P = 318 kN with nonlinear Hertz and 0 unstable; the damped bound
    is 3.22e-4 s."""
    for dt, speed in [(4.0e-4, "40.0"), (4.74e-4, "40.0"), (3.5e-4, "100.0")]:
        with pytest.raises(ModelError) as err:
            plan_case(_zhai_case(dt, speed=speed))
        assert err.value.key == "run.dt" and "damped" in str(err.value)


def test_zhai_near_its_bound_converges_or_is_flagged():
    """Nonlinear Hertz, Zhai: at 90 % and 98 % of the damped bound sigma_P equals that at
    half the bound (the method's O(dt²) error, here < 1e-3 relative, is the tolerance); at
    the bound itself every realisation whose force rose above static is flagged (the
    stiffened Hertz springs put the step outside the stability region), none is averaged."""
    bound = plan_case(_zhai_case('"auto"')).dt / 0.5

    def result(f):
        return runner.run_case(_zhai_case(repr(f * bound)), 7, advance=reference.advance)

    def sigma(res):
        assert not res.unstable.any()
        return np.sqrt(np.mean(res.summaries["rms"] ** 2, axis=0))

    s_ref = sigma(result(0.5))
    for f in (0.9, 0.98):
        assert sigma(result(f)) == pytest.approx(s_ref, rel=1e-3)
    edge = result(1.0)
    rose = np.max(edge.summaries["max"] - edge.static, axis=1) > 0.0
    assert rose.any() and np.array_equal(edge.unstable, rose | edge.unstable)
    assert edge.unstable[rose].all()


def test_the_stiffening_limit_follows_the_step():
    auto = plan_case(_zhai_case('"auto"'))
    assert auto.hertz_limit == pytest.approx(HERTZ_FACTOR_CAP)
    near = plan_case(_zhai_case(repr(0.9 / 0.5 * auto.dt)))
    # omega of the wheel-on-Hertz mode grows about as sqrt(s): s ~ (1 / 0.9)^2 = 1.23
    assert 1.1 < near.hertz_limit < 1.45


def test_profiles_depend_only_on_seed_case_and_realisation():
    sampler = ProfileSampler.for_case(make_psd("fra-fryba", 4), 500, np.array([0.0, -5.2]),
                                      300.0)
    a = sampler.sample(3, 1, range(0, 10)).values
    b = sampler.sample(3, 1, range(6, 8)).values
    np.testing.assert_array_equal(a[6:8], b)
    assert not np.allclose(a[0], sampler.sample(3, 2, range(0, 1)).values[0])
    # the grid is the trig series itself
    x = np.arange(40) * sampler.dx
    direct = sampler.series.evaluate(x, sampler.series.phases(realisation_rng(3, 1, 6)))
    np.testing.assert_allclose(b[0, :40], direct, rtol=0, atol=1e-12 * np.abs(direct).max())
    # covers the wheels with the interpolation stencil
    assert sampler.x0 - 5.2 >= sampler.dx
    assert (sampler.n_points - 3) * sampler.dx >= sampler.x0 + 300.0


def test_the_trig_generator_is_the_direct_sum_of_the_fft_series():
    """``irregularity.generator`` is honoured: "trig" evaluates the cosine sum directly, "fft"
    the same series by inverse FFT; they agree to round-off (1e-12 of the RMS)."""
    wheel_x = np.array([0.0, -5.2])
    grids = {g: ProfileSampler.for_case(make_psd("fra-fryba", 4), 300, wheel_x, 150.0, g)
             .sample(7, 1, range(3, 5)) for g in ("trig", "fft")}
    a, b = grids["trig"].values, grids["fft"].values
    assert a.shape == b.shape and np.std(a) > 0
    # measured 3.6e-15: the FFT's round-off on 300 terms
    assert np.max(np.abs(a - b)) < 1e-12 * np.std(a)
    assert not np.array_equal(a, b)  # two evaluations, not one path for both
