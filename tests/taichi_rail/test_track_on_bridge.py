"""The track on the bridge (thesis §7.4): rail, pads, sleepers and ballast on the FE beam."""

import numpy as np
import pytest

from ensembles.case_plan import plan_case
from ensembles.spec import load_campaign
from taichi_rail.errors import ModelError
from taichi_rail.tracks.bridge import BridgeTrack
from taichi_rail.tracks.track_on_bridge import static_probe_max
from taichi_rail.vehicles import assemble_train, vehicle_preset

CASE_STUDY = dict(span=30.0, E=2.943e10, I=3.81, mu=3.4088e4, elements=26)


def test_mesh_is_symmetric_banded_and_whole_bays():
    mesh = BridgeTrack(**CASE_STUDY, with_track=True).fixed_mesh()
    assert np.allclose(mesh.K, mesh.K.T) and np.allclose(mesh.M, mesh.M.T)
    assert mesh.band <= 16  # DOFs ordered along the track
    assert mesh.length == pytest.approx(81 * 0.6)  # >= 30 + 2 x 9.2, whole bays
    assert mesh.x_start == pytest.approx(-(81 * 0.6 - 30.0) / 2)
    assert np.all(np.linalg.eigvalsh(mesh.K) > 0)  # free rail ends held by the pads


def test_stiff_track_carries_the_load_like_the_bare_bridge():
    """Static max mid-span deflection of class-181: with pads and ballast 1000x stiffer the
    track adds only load spreading over a 0.6 m bay, so it tends to the bare bridge's value
    (within 0.2 %); with the §7.4 values it is within 0.5 % (measured -0.05 %)."""
    vm = assemble_train(vehicle_preset("class-181"))
    bare = BridgeTrack(**CASE_STUDY).static_midspan_max(vm.wheel_x, vm.static_loads)
    soft = static_probe_max(BridgeTrack(**CASE_STUDY, with_track=True).fixed_mesh(), 0,
                            vm.wheel_x, vm.static_loads)
    stiff = static_probe_max(BridgeTrack(**CASE_STUDY, with_track=True, k_pad=4e11,
                                         k_ballast=6.32e10).fixed_mesh(), 0,
                             vm.wheel_x, vm.static_loads)
    assert stiff == pytest.approx(bare, rel=2e-3)
    assert soft == pytest.approx(bare, rel=5e-3)


def _campaign(warmup: float, distance: float, approach: float = 20.0) -> str:
    return f"""
[campaign]
name = "tob"
[vehicle]
preset = "class-181"
[track]
model = "bridge"
span = 30.0
E = 2.943e10
I = 3.81
mu = 3.4088e4
elements = 26
with_track = true
approach = {approach}
[irregularity]
psd = "none"
[run]
speed = 40.0
distance = {distance}
warmup = {warmup}
"""


def test_the_wheels_must_stay_on_the_rail():
    plan_case(load_campaign(_campaign(10.0, 60.0)).cases[0])
    with pytest.raises(ModelError, match="run.warmup"):
        plan_case(load_campaign(_campaign(12.0, 60.0)).cases[0])
    with pytest.raises(ModelError, match="run.distance"):
        plan_case(load_campaign(_campaign(10.0, 61.0)).cases[0])


@pytest.mark.slow
def test_impact_factor_with_and_without_the_track():
    """Thesis §7.4: at 40 m/s the track does not change the IF (1.078 both). Ours: 1.0742
    with (1.0743 on the thesis's rail mesh), 1.0757 without (0.14 % apart); tolerance 0.5 %."""
    from ensembles.runner import run_case

    text = _campaign(10.0, 60.0)
    with_track = run_case(load_campaign(text).cases[0], 1).outputs["impact_factor"][0]
    bare = run_case(load_campaign(text.replace("with_track = true", "with_track = false"))
                    .cases[0], 1).outputs["impact_factor"][0]
    assert with_track == pytest.approx(bare, rel=5e-3)
    assert 1.05 < bare < 1.10
