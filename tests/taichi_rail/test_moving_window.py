"""The moving window on ``fe-discrete``: the mesh follows the vehicle by whole bays.

Checked against two independent things: the numpy reference (same shifts, to round-off) and
the fixed 42 m model on a segment both can run (same contact force, same sleeper-passing
spectrum: the window only drops the track's response far behind the vehicle and restarts the
far bay at rest, where the response of a wheel 20 m away has decayed).
"""

import numpy as np
import pytest
from scipy import signal

from taichi_rail import fixed_mesh_model, kernels, reference
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid
from taichi_rail.contact import HertzContact
from taichi_rail.records import Records
from taichi_rail.system import System
from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
from taichi_rail.vehicles import vehicle_preset

SPEED, DT = 40.0, 3.0e-5  # dt below the auto value 3.10e-5 s of this system (the thesis
# mesh, THESIS_MESH, on which every check here runs: the window's logic is the mesh's)
STATIC = 149034.5  # bogie-ch6 static wheel load [N]


def _profiles(R: int) -> ProfileGrid:
    """A smooth random irregularity (wavelengths 1.5–10 m, 0.3 mm RMS) on a 5 cm grid."""
    rng = np.random.default_rng(1)
    x = np.arange(0.0, 40.0, 0.05)
    values = np.zeros((R, x.size))
    for _ in range(30):
        lam, ph = rng.uniform(1.5, 10.0), rng.uniform(0.0, 2 * np.pi, R)
        values += 0.3e-3 / np.sqrt(30) * np.cos(2 * np.pi * x[None] / lam + ph[:, None])
    return ProfileGrid(np.ascontiguousarray(values), 0.05, 5.0)


def _run(track: FEDiscreteTrack, x_lead0: float, steps: int, advance, prof: ProfileGrid):
    model = fixed_mesh_model.build_mesh_model(System(vehicle_preset("bogie-ch6"), track,
                                               HertzContact(), SPEED), x_lead0=x_lead0)
    R = prof.values.shape[0]
    xi0 = prof.at(np.broadcast_to(prof.x0 + model.wheel_x, (R, model.n_w)).copy())
    y = fixed_mesh_model.static_equilibrium(model, xi0)
    state = EnsembleState(y, np.zeros_like(y), np.zeros_like(y),
                          model.contact_forces(y, xi0))
    rec = Records.empty(R, model.n_w, n_track=model.n_track_stats, histories=R,
                        n_hist=steps // 10, every=10)
    advance(model, "rk4", state, rec, prof, steps=steps, dt=DT)
    return model, state, rec


def test_window_shift_is_the_reference_shift():
    """Three shifts (every 500 steps) in 1600 steps: kernel = numpy reference to round-off."""
    prof = _profiles(2)
    track = FEDiscreteTrack(**THESIS_MESH, moving_window=True)
    model, s_ref, r_ref = _run(track, 22.5, 1600, reference.advance, prof)
    assert model.window_offset(1599, DT) == pytest.approx(3 * 0.6)
    _, s_ker, r_ker = _run(track, 22.5, 1600, kernels.advance, prof)
    assert np.max(np.abs(s_ker.force - s_ref.force)) < 1e-9 * STATIC
    assert np.max(np.abs(s_ker.y - s_ref.y)) < 1e-12
    assert np.allclose(r_ker.track, r_ref.track, rtol=1e-9)


def test_window_gives_the_fixed_track_response():
    """11.5 m (19 shifts) against the fixed 42 m mesh started at the same place in the bay
    (15.3 m = 22.5 m - 12 bays) on the same profile: max |ΔP| < 1e-3 P_s (measured 1.9e-4),
    sigma_P within 1e-4 (measured 8e-6) and the PSD at the sleeper-passing frequency c/bay
    within 1 %."""
    prof = _profiles(2)
    steps = int(11.5 / SPEED / DT)
    _, _, fixed = _run(FEDiscreteTrack(**THESIS_MESH), 15.3, steps, kernels.advance, prof)
    _, _, window = _run(FEDiscreteTrack(**THESIS_MESH, moving_window=True), 22.5, steps,
                        kernels.advance, prof)
    hf, hw = fixed.history - STATIC, window.history - STATIC
    assert np.nanmax(np.abs(hf - hw)) < 1e-3 * STATIC
    assert np.nanstd(hw) / np.nanstd(hf) == pytest.approx(1.0, abs=1e-4)
    fs = 1.0 / (10 * DT)
    f, pf = signal.welch(hf[0, :, 0], fs=fs, nperseg=256)
    _, pw = signal.welch(hw[0, :, 0], fs=fs, nperseg=256)
    k = np.argmin(np.abs(f - SPEED / 0.6))
    assert pw[k] / pf[k] == pytest.approx(1.0, rel=0.01)


def test_a_long_run_beyond_the_track_length():
    """60 m on a 42 m window: finite, the vehicle stays on the mesh (force near static)."""
    prof = ProfileGrid(np.zeros((1, 2000)), 0.05, 5.0)
    steps = int(60.0 / SPEED / DT)
    model, state, rec = _run(FEDiscreteTrack(**THESIS_MESH, moving_window=True), 22.5, steps,
                             kernels.advance, prof)
    assert np.all(np.isfinite(state.y))
    x = model.wheel_positions(steps * DT, model.window_offset(steps, DT))
    assert 22.5 <= x[0] < 22.5 + 0.6 + 1e-9
    assert np.nanmax(np.abs(rec.history - STATIC)) < 0.15 * STATIC
