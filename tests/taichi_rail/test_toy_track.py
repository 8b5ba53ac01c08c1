"""A new track is one module: a toy track registered here, and nowhere else, runs end to end
(campaign parsing, presets, the frequency-domain prediction, the Monte Carlo run, the store
and the report) through the generic code."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from ensembles import cli, runner
from ensembles.spec import load_campaign
from taichi_rail.errors import check_positive
from taichi_rail.tracks import TRACK_MODELS
from taichi_rail.tracks.base import TrackMatrices, TrackModel, parameter


@dataclass(frozen=True)
class TwoLayerTrack(TrackModel):
    """Under each wheel a rail mass on a pad, on a sleeper mass on ballast, travelling with
    the wheel (2 DOFs per wheel): a track the project does not ship."""

    m_rail: float = parameter(60.0, "kg", "rail mass per wheel")
    k_pad: float = parameter(3.0e8, "N/m", "pad stiffness")
    c_pad: float = parameter(5.0e4, "N s/m", "pad damping")
    m_sleeper: float = parameter(150.0, "kg", "sleeper mass per wheel")
    k_ballast: float = parameter(6.0e7, "N/m", "ballast stiffness")
    c_ballast: float = parameter(1.0e5, "N s/m", "ballast damping")

    model = "two-layer"
    source = "a test of the track interface"

    def __post_init__(self) -> None:
        for name, unit in (("m_rail", "kg"), ("k_pad", "N/m"), ("m_sleeper", "kg"),
                           ("k_ballast", "N/m")):
            check_positive(f"track.{name}", getattr(self, name), unit)

    def matrices(self, wheel_x: np.ndarray, speed: float = 0.0) -> TrackMatrices:
        n_w = np.asarray(wheel_x).size
        m = np.diag([self.m_rail, self.m_sleeper])
        k = np.array([[self.k_pad, -self.k_pad], [-self.k_pad, self.k_pad + self.k_ballast]])
        c = np.array([[self.c_pad, -self.c_pad], [-self.c_pad, self.c_pad + self.c_ballast]])
        eye = np.eye(n_w)
        labels = tuple(f"track{j}.{p}" for j in range(n_w) for p in ("rail", "sleeper"))
        return TrackMatrices(np.kron(eye, m), np.kron(eye, c), np.kron(eye, k),
                             2 * np.arange(n_w), labels)


TEXT = """
[campaign]
name = "toy"
seed = 3
[vehicle]
preset = "flat-wagon"
[track]
model = "two-layer"
k_pad = 2.5e8
[contact]
model = "hertz-linear"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = 700.0
warmup = 100.0
[ensemble]
size = 256
chunk = 128
"""


@pytest.fixture()
def toy(monkeypatch):
    monkeypatch.setitem(TRACK_MODELS, TwoLayerTrack.model, TwoLayerTrack)


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
def test_a_toy_track_runs_end_to_end(toy, tmp_path, capsys):
    campaign = load_campaign(TEXT)
    assert campaign.cases[0].system.track == TwoLayerTrack(k_pad=2.5e8)
    assert TwoLayerTrack.PARAMETERS["k_pad"].unit == "N/m"
    with pytest.raises(ValueError, match="track.k_ballast"):
        load_campaign(TEXT.replace("k_pad = 2.5e8", "k_ballast = -1.0"))
    out = runner.run_campaign(campaign, out=tmp_path / "toy.zarr", arch="cpu")
    case = out["cases"][0]
    assert case["unstable"] == 0 and set(case["outputs"]) == {"contact_force_peak"}
    for w in case["wheels"]:
        lo, hi = w["std"]["ci95"]
        # linearised Hertz: the Monte Carlo against the frequency domain of the same
        # matrices, as a z-score on the variance (half-width of the CI is 1.96 sigma)
        z = (w["std"]["estimate"] ** 2 - w["predicted"]["std"] ** 2) / (
            (hi**2 - lo**2) / (2 * 1.96))
        assert abs(z) < 3.0, (w, z)
    assert cli.main(["presets", "--json"]) == 0
    assert '"two-layer"' in capsys.readouterr().out
    assert cli.main(["report", str(tmp_path / "toy.zarr"), "--out", str(tmp_path / "r")]) == 0
    report = (tmp_path / "r" / "report.md").read_text()
    assert "# Campaign `toy`" in report and "| 0 | – | 1 |" in report
