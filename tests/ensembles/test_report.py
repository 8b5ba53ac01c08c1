"""``taichi-rail report``: report.md with the run's numbers and the PNG figures; the PSD of
kept histories in route frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest
import zarr
from scipy.integrate import trapezoid
from test_resume import campaign_text

from ensembles import cli, runner
from ensembles import reporting as report
from ensembles.spec import load_campaign

pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("rep") / "small.zarr"
    out = runner.run_campaign(load_campaign(campaign_text(size=24, chunk=8, distance=1200.0,
                                                          histories=2)), out=path, arch="cpu")
    return path, out


def test_report_has_the_tables_and_figures(tmp_path, small_store):
    path, out = small_store
    assert cli.main(["report", str(path), "--out", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "report.md").read_text()
    names = sorted(p.name for p in (tmp_path / "r").glob("*.png"))
    expected = ["sweep_run_speed.png"] + [f"case{c:03d}_{kind}.png" for c in (0, 1)
                                          for kind in ("extremes", "force_pdf", "histories",
                                                       "outputs", "psd")]
    assert names == sorted(expected)
    for name in names:
        data = (tmp_path / "r" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
        assert f"]({name})" in md
    for case in out["cases"]:
        assert f"## Case {case['index']}: run.speed = {case['sweep']['run.speed']}" in md
        for w in case["wheels"]:
            est, (lo, hi) = w["std"]["estimate"], w["std"]["ci95"]
            z = report.z_score(est, (lo, hi), w["predicted"]["std"])
            assert f"| {est:.1f} | [{lo:.1f}, {hi:.1f}] | {w['predicted']['std']:.1f} | " \
                   f"{z:.2f} |" in md
            assert f"| {w['wheel']} | max | {w['max']['mean']:.1f} |" in md
        peak = case["outputs"]["contact_force_peak"]
        assert f"| contact_force_peak [N] | {peak['mean']:.1f} |" in md
    assert "Up-crossings of P_s + 3000.0 N" in md and "Incomplete" not in md


def test_report_of_an_incomplete_store_says_so(tmp_path, small_store):
    import shutil

    path, out = small_store
    part = tmp_path / "part.zarr"
    shutil.copytree(path, part)
    group = zarr.open_group(str(part), mode="r+", use_consolidated=False)
    group["chunks/done"][1, 2] = 0
    md = report.write_report(part, tmp_path / "p").read_text()
    assert "Incomplete store: 5 of 6 chunks finished" in md
    assert "| 1 | run.speed = 45.0 | 0 |" in md and "| 16 / 24 | 0 |" in md


def test_history_psd_of_a_cosine():
    """A cosine of route frequency Omega0 [rad/m], amplitude A [N], at speed c: the PSD in
    route frequency peaks at Omega0 and integrates to A²/2."""
    c, A, Om0, dt = 40.0, 500.0, 0.3, 0.005
    t = np.arange(1, 20001) * dt
    static = np.array([1.0e5])
    force = (static + A * np.cos(Om0 * c * t + 0.4))[None, :, None].repeat(2, axis=0)
    Om, S = report.history_psd(t, force, static, c, warmup=100.0)
    assert Om[np.argmax(S[:, 0])] == pytest.approx(Om0, abs=2 * (Om[1] - Om[0]))
    assert trapezoid(S[:, 0], Om) == pytest.approx(A**2 / 2, rel=0.02)
    assert math.isclose(Om[-1], math.pi / (c * dt), rel_tol=1e-6)  # Nyquist in rad/m


FE_DEFECT = """
[campaign]
name = "fe-defects"
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
[irregularity]
psd = "none"
[[defect]]
{defect}
[run]
speed = 40.0
distance = 11.0
warmup = 7.0
[ensemble]
size = 2
"""


@pytest.mark.parametrize(("defect", "heading"), [
    ('kind = "wheel-flat"\nphase = "grid"', "Wheel flat: impact force"),
    ('kind = "dipped-joint"\nposition = "grid"', "Dipped joint beside Jenkins"),
])
def test_report_of_fe_defect_campaigns(tmp_path, defect, heading):
    """Ch. 6 sections: the phase-study figure of a wheel-flat "grid" ensemble, and the
    dipped-joint peaks beside Jenkins's P1/P2 with its parameters."""
    from ensembles.reporting import write_report
    from ensembles.runner import run_campaign
    from ensembles.spec import load_campaign

    camp = load_campaign(FE_DEFECT.format(defect=defect))
    run_campaign(camp, out=tmp_path / "s.zarr")
    text = write_report(tmp_path / "s.zarr", tmp_path / "rep").read_text()
    assert heading in text
    if "flat" in defect:
        assert (tmp_path / "rep" / "wheel_flat_phase.png").stat().st_size > 5000
    else:
        assert "M_T1 = 33.6 kg" in text and "| 40.0 |" in text


def test_a_deterministic_case_says_so_in_place_of_a_ci(tmp_path):
    """A smooth case of one realisation showed a CI of "[0.0, –]"; it says what it is."""
    text = campaign_text(size=1, chunk=1, distance=300.0, histories=0, name="smooth")
    text = text.replace('psd = "fra-fryba"\ntrack_class = 4', 'psd = "none"')
    path = tmp_path / "smooth.zarr"
    runner.run_campaign(load_campaign(text), out=path, arch="cpu")
    assert cli.main(["report", str(path), "--out", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "report.md").read_text()
    assert "deterministic (1 realisation)" in md and "[0.0, –]" not in md


def test_a_second_report_into_the_same_folder_says_it_overwrites(tmp_path, small_store,
                                                                  capsys):
    path, _ = small_store
    assert cli.main(["report", str(path), "--out", str(tmp_path / "r")]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(path), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists and is overwritten" in err[0], err
