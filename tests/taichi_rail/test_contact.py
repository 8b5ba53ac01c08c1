"""Hertz contact: the docs/model.md §9 k_H rows and the consistency of the two laws."""

import numpy as np
import pytest

from taichi_rail.contact import HertzContact, linear_hertz_stiffness, static_compression
from taichi_rail.errors import ModelError


@pytest.mark.parametrize(("load", "c_H", "ref"), [
    (228e3, 1e11, 1.96e9), (153e3, 1e11, 1.72e9), (101.043e3, 93e9, 1.43e9),
    (226.043e3, 93e9, 1.88e9)])
def test_k_h_matches_thesis(load, c_H, ref):
    # docs/model.md §9: 1 % (the thesis prints 3 significant figures).
    assert linear_hertz_stiffness(load, c_H) == pytest.approx(ref, rel=0.01)


def test_linear_law_is_the_tangent_of_the_nonlinear_law():
    nl, lin = HertzContact(), HertzContact(linear=True)
    Ps = 150e3
    ds = static_compression(Ps)
    assert nl.force(ds, Ps) == pytest.approx(Ps, rel=1e-12)
    assert lin.force(ds, Ps) == pytest.approx(Ps, rel=1e-12)
    h = ds * 1e-6
    slope = (nl.force(ds + h, Ps) - nl.force(ds - h, Ps)) / (2 * h)
    assert slope == pytest.approx(lin.stiffness(Ps), rel=1e-9)


def test_no_tension_in_nonlinear_law_but_in_linear():
    Ps = 100e3
    delta = np.array([-1e-4, 0.0])
    assert np.all(HertzContact().force(delta, Ps) == 0.0)
    assert np.all(HertzContact(linear=True).force(delta, Ps) < 0.0)


def test_bad_contact():
    with pytest.raises(ModelError, match="contact.c_H"):
        HertzContact(c_H=-1.0)
    with pytest.raises(ModelError, match="contact.model"):
        HertzContact.from_model("hertzian")
