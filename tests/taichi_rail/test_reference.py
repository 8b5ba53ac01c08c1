"""The numpy reference pieces: interpolation, static equilibrium, records."""

from __future__ import annotations

import numpy as np
import pytest

from taichi_rail import HertzContact, System, vehicle_preset
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model, catmull_rom
from taichi_rail.contact import static_compression
from taichi_rail.records import (
    ABOVE,
    COUNT,
    LOSS,
    MAX,
    MIN,
    SUM,
    SUMSQ,
    UPCROSS,
    UPCROSS_HYSTERESIS,
    Records,
)
from taichi_rail.reference import advance
from taichi_rail.tracks import DiscreteMassTrack, RigidTrack
from taichi_rail.vehicles import GRAVITY


def test_catmull_rom_reproduces_quadratics_and_grid_values():
    x = np.arange(12) * 0.5
    values = np.stack([0.3 - 1.2 * x + 0.7 * x**2, np.sin(x)])
    s = np.array([[1.0, 2.25, 5.5, 8.999], [1.0, 3.0, 4.0, 7.0]])
    out = catmull_rom(values, s)
    xs = s[0] * 0.5
    np.testing.assert_allclose(out[0], 0.3 - 1.2 * xs + 0.7 * xs**2, rtol=1e-13)
    np.testing.assert_allclose(out[1], np.sin(s[1] * 0.5), rtol=1e-14)  # at grid points


@pytest.mark.parametrize("linear", [False, True])
@pytest.mark.parametrize("preset", ["flat-wagon", "class-181", "bogie-ch5"])
def test_static_equilibrium_with_irregularity(preset, linear):
    system = System(vehicle_preset(preset), DiscreteMassTrack(), HertzContact(linear=linear),
                    30.0)
    model = build_model(system)
    xi0 = np.random.default_rng(3).normal(0.0, 2e-3, (3, model.n_w))
    state = EnsembleState.at_rest(model, xi0)
    # the contact forces are the statically determinate loads, whatever xi0
    np.testing.assert_allclose(state.force, np.broadcast_to(model.static_loads, xi0.shape),
                               rtol=1e-10)
    a = model.acceleration(state.y, state.v, state.force)
    assert np.max(np.abs(a)) < 1e-8 * GRAVITY  # force balance to round-off
    # each track mass carries its static load plus its own weight on its spring
    track = system.track
    u = state.y[:, model.contact_dofs]
    np.testing.assert_allclose(u, np.broadcast_to(
        (model.static_loads + track.m_g * GRAVITY) / track.k_g, u.shape), rtol=1e-10)
    # and each wheel sits delta_s below rail + irregularity
    delta = state.y[:, model.wheel_dofs] - u - xi0
    np.testing.assert_allclose(delta, np.broadcast_to(
        static_compression(model.static_loads, model.c_H), xi0.shape), rtol=1e-9)


def test_records_update_counts_crossings_and_loss():
    rec = Records.empty(1, 1, histories=1, n_hist=3, every=2, level=1.0, record_from=2)
    static = np.array([10.0])
    seq = [12.0, 10.0, 12.0, 0.0, 12.0, 11.5, 10.5]  # steps 1..7; steps >= 2 recorded
    for step, p in enumerate(seq, start=1):
        rec.update(step, np.array([[p]]), static, dt=0.1)
    st = rec.stats[0, 0]
    recorded = np.array(seq[1:]) - 10.0
    assert st[COUNT] == 6
    assert st[SUM] == pytest.approx(recorded.sum())
    assert st[SUMSQ] == pytest.approx(np.sum(recorded**2))
    assert (st[MAX], st[MIN]) == (12.0, 0.0)
    assert st[LOSS] == pytest.approx(0.1)
    # recorded dP: 0, 2, -10, 2, 1.5, 0.5 -> above 1: F T F T T F -> up-crossings 2
    assert st[UPCROSS] == 2 and st[ABOVE] == 0
    np.testing.assert_array_equal(rec.history[0, :, 0], [10.0, 0.0, 11.5])


def test_upcrossings_do_not_count_round_off_about_the_level():
    """The hysteresis of UPCROSS_HYSTERESIS P_s (1e-4 N here): a force jittering by 1e-11 N
    about the level adds no up-crossing; one that falls 1 N below and rises again does."""
    rec = Records.empty(1, 1, level=0.0)
    static = np.array([1e5])
    jitter = [1e5 + 1e-11, 1e5 - 1e-11] * 20
    seq = [1e5 - 1.0, *jitter, 1e5 - 1.0, 1e5 + 1.0, *jitter]
    for step, p in enumerate(seq, start=1):
        rec.update(step, np.array([[p]]), static, dt=0.1)
    assert rec.stats[0, 0, UPCROSS] == 2
    assert UPCROSS_HYSTERESIS * static[0] > 1e3 * 1e-11  # the band is far above the jitter


def test_reference_rigid_smooth_track_is_still():
    system = System(vehicle_preset("class-181"), RigidTrack(), HertzContact(), 40.0)
    model = build_model(system)
    state = EnsembleState.at_rest(model, np.zeros((2, model.n_w)))
    y0 = state.y.copy()
    rec = Records.empty(2, model.n_w)
    advance(model, "zhai", state, rec, ProfileGrid(np.zeros((2, 6)), 1e4, 2e4), steps=200,
            dt=1e-4)
    # pitch angles are ~1e-18 rad (round-off of a symmetric vehicle): compare on the scale
    np.testing.assert_allclose(state.y, y0, rtol=0, atol=1e-10 * np.max(np.abs(y0)))
    assert state.step == 200
    np.testing.assert_allclose(rec.stats[..., MAX], np.broadcast_to(model.static_loads,
                                                                    (2, model.n_w)), rtol=1e-10)


def test_time_domain_refuses_tracks_it_cannot_integrate():
    # beam-fd is integrated since the banded track hook (tests/taichi_rail/
    # test_beam_time_domain.py); the FE track on a fixed mesh has no co-moving matrices
    from taichi_rail.errors import ModelError
    from taichi_rail.tracks.fe_discrete import FEDiscreteTrack

    with pytest.raises(ModelError) as err:
        build_model(System(vehicle_preset("flat-wagon"), FEDiscreteTrack(), HertzContact(),
                           40.0))
    assert err.value.key == "track.model" and err.value.value == "fe-discrete"
