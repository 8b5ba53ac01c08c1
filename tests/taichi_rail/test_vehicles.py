"""Vehicle descriptions: presets, statics, matrices, trains, validation."""

import numpy as np
import pytest

from taichi_rail.errors import ModelError
from taichi_rail.vehicles import (
    GRAVITY,
    VEHICLE_PRESETS,
    Body,
    Suspension,
    Train,
    Vehicle,
    Wheelset,
    assemble_train,
    vehicle_preset,
)


@pytest.mark.parametrize("name", sorted(VEHICLE_PRESETS))
def test_preset_static_loads_match_spec(name):
    # docs/model.md §4 quotes static loads to 4-6 significant figures: 1e-5 relative.
    preset = VEHICLE_PRESETS[name]
    model = assemble_train(preset.build())
    assert model.static_loads == pytest.approx(preset.expected_static_load, rel=1e-5)


@pytest.mark.parametrize("name", sorted(VEHICLE_PRESETS))
def test_static_loads_balance_weight_and_preloads(name):
    veh = vehicle_preset(name)
    model = assemble_train(veh)
    weight = GRAVITY * (sum(b.mass for b in veh.bodies) + sum(w.mass for w in veh.wheelsets))
    weight += sum(p.force for p in veh.preloads)
    assert model.static_loads.sum() == pytest.approx(weight, rel=1e-12)


@pytest.mark.parametrize("name", sorted(VEHICLE_PRESETS))
def test_matrices_symmetric_and_rigid_modes(name):
    model = assemble_train(vehicle_preset(name))
    for A in (model.M, model.C, model.K):
        np.testing.assert_allclose(A, A.T, atol=0)
    # A free vehicle (no track) translates as a rigid body: K @ (uniform bounce) = 0.
    bounce = np.array([1.0 if lab.endswith(".z") else 0.0 for lab in model.dof_labels])
    np.testing.assert_allclose(model.K @ bounce, 0.0, atol=1e-6 * np.abs(model.K).max())


def test_flat_wagon_matrices_by_hand():
    """Stiffness of the flat wagon written out by hand (thesis Fig. 4.1, absolute DOFs)."""
    m = assemble_train(vehicle_preset("flat-wagon"))
    kb, a, b = 3.6e6, 2.6, 2.6
    # DOFs: z_c, theta (nose down), z_wf (x = +a), z_wr (x = -b)
    K = np.array([[2 * kb, kb * (a - b), -kb, -kb],
                  [kb * (a - b), kb * (a * a + b * b), -kb * a, kb * b],
                  [-kb, -kb * a, kb, 0.0],
                  [-kb, kb * b, 0.0, kb]])
    np.testing.assert_allclose(m.K, K, rtol=1e-14)
    np.testing.assert_allclose(np.diag(m.M), [40770.0, 2.2e5, 1925.0, 1925.0])


def test_train_positions_and_gaps():
    loco = vehicle_preset("class-181")
    coach = vehicle_preset("mark3-coach")
    train = Train((loco, coach), (0.0, 1.0))
    m = assemble_train(train)
    assert m.n_wheels == 8
    assert m.wheel_x[0] == 0.0
    assert np.all(np.diff(m.wheel_x) < 0)
    # loco: 4 wheels spanning 2*3.429 + 2*1.235; coach front wheel after loco rear overhang,
    # the gap and the coach front overhang.
    loco_span = 2 * 3.429 + 2 * 1.235
    loco_overhang = 0.5 * (13.424 - loco_span)
    coach_overhang = 0.5 * (23.0 - (2 * 6.7 + 2 * 1.3))
    assert m.wheel_x[3] == pytest.approx(-loco_span)
    assert m.wheel_x[4] == pytest.approx(-loco_span - loco_overhang - 1.0 - coach_overhang)
    assert list(m.vehicle_of_wheel) == [0] * 4 + [1] * 4


def test_two_dof_static_load_sets_preload():
    veh = vehicle_preset("loco-2dof", m_b=20000.0)
    assert assemble_train(veh).static_loads[0] == pytest.approx(228e3)


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"m_b": -1.0}, "vehicle.m_b"),
    ({"k_b": float("nan")}, "vehicle.k_b"),
    ({"bogus": 1.0}, "vehicle.bogus"),
    ({"static_load": 1000.0}, "vehicle.static_load"),
])
def test_bad_parameters_name_the_key(kwargs, key):
    with pytest.raises(ModelError) as err:
        vehicle_preset("loco-2dof", **kwargs)
    assert err.value.key == key
    assert isinstance(err.value, ValueError)


def test_unknown_preset():
    with pytest.raises(ModelError, match="vehicle.preset"):
        vehicle_preset("tgv")


def test_mechanism_is_refused():
    veh = Vehicle("pitching", bodies=(Body("car", 1000.0, 500.0, 0.0),),
                  wheelsets=(Wheelset("w", 100.0, 0.0),),
                  suspensions=(Suspension("car", "w", 0.0, 1e6, 0.0),))
    with pytest.raises(ModelError, match="suspensions"):
        assemble_train(veh)
