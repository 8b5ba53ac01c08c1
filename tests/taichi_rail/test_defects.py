"""Discrete defects (docs/model.md §6): wheel flat (eq 6.5), dipped joint, hung sleepers, phases."""

import math

import numpy as np
import pytest

from taichi_rail.defects import (
    DEFECT_KINDS,
    DippedJoint,
    HungSleepers,
    WheelFlat,
    ballast_scale,
    phase_grid,
    sample_phase,
    wheel_flat_depth,
)
from taichi_rail.errors import ModelError


# ---------------------------------------------------------------------------- wheel flat
def test_wheel_flat_profile():
    flat = WheelFlat(phase=1.0)
    L, d, C = 0.09, 0.00093, 2 * math.pi * 0.40
    assert flat.circumference == pytest.approx(C)
    # max d at s = L/2, zero at the ends and outside, zero before the first impact
    assert flat.depth_at(1.0 + L / 2) == pytest.approx(d, rel=1e-14)
    assert flat.depth_at(1.0) == 0.0
    x = np.array([0.0, 0.5, 0.99, 1.0 + L, 1.0 + L + 0.01, 1.0 + C / 2, 1.0 + C - 1e-6])
    np.testing.assert_array_equal(flat.depth_at(x), 0.0)
    s = np.linspace(0.0, L, 1001, endpoint=False)
    f = flat.depth_at(1.0 + s)
    # round-off of forming 1.0 + s and subtracting the phase again: ~2e-16 m in s, times
    # the steepest slope π d / L = 0.032, is < 1e-17 m
    np.testing.assert_allclose(f, d / 2 * (1 - np.cos(2 * np.pi * s / L)), rtol=1e-12,
                               atol=1e-17)
    assert f.min() >= 0.0 and f.max() <= d
    # periodic with 2π r
    for k in (1, 2, 7):
        np.testing.assert_allclose(flat.depth_at(1.0 + k * C + s), f, rtol=0, atol=1e-15)
    np.testing.assert_allclose(flat.impact_starts(1.0 + 2.5 * C), 1.0 + C * np.arange(3))
    assert flat.impact_starts(0.5).size == 0


def test_wheel_flat_is_c1():
    flat = WheelFlat(phase=0.2)
    h = 1e-7
    x = np.linspace(0.0, 0.2 + 2 * flat.circumference, 200_001)
    fd = (flat.depth_at(x + h) - flat.depth_at(x - h)) / (2 * h)
    # central differences of a C¹ function with curvature bounded by d/2 (2π/L)² = 2.3 /m:
    # error <= h · 2.3 ≈ 2e-7, against slopes up to π d / L = 0.032.
    np.testing.assert_allclose(fd, flat.slope_at(x), rtol=0, atol=1e-6)
    # slope vanishes where the flat starts and ends: no jump in dξ/dx (1e-9 m away the
    # slope is at most curvature × 1e-9 = 2.3e-9)
    ends = 0.2 + np.array([0.0, flat.length, flat.circumference, flat.circumference + flat.length])
    np.testing.assert_allclose(flat.slope_at(ends - 1e-9), 0.0, atol=5e-9)
    np.testing.assert_allclose(flat.slope_at(ends + 1e-9), 0.0, atol=5e-9)
    assert np.max(np.abs(flat.slope_at(x))) == pytest.approx(math.pi * flat.depth / flat.length,
                                                             rel=1e-6)


def test_wheel_flat_vectorised_over_realisations():
    phases = np.array([0.0, 0.1, 0.25])[:, None]
    depth = np.array([0.5e-3, 0.93e-3, 1.2e-3])[:, None]
    x = np.linspace(0.0, 5.0, 3001)[None, :]
    f = wheel_flat_depth(x, depth=depth, phase=phases)
    assert f.shape == (3, 3001)
    for r in range(3):
        one = WheelFlat(depth=float(depth[r, 0]), phase=float(phases[r, 0])).depth_at(x[0])
        np.testing.assert_array_equal(f[r], one)


def test_wheel_flat_validation():
    for kw, key in ((dict(length=0.0), "defect.length"), (dict(length=3.0), "defect.length"),
                    (dict(depth=-1e-3), "defect.depth"), (dict(depth=0.5), "defect.depth"),
                    (dict(radius=float("inf")), "defect.radius"),
                    (dict(phase=-0.1), "defect.phase"), (dict(wheel=-1), "defect.wheel"),
                    (dict(wheel=1.0), "defect.wheel"), (dict(wheel=True), "defect.wheel")):
        with pytest.raises(ModelError, match=key.replace(".", r"\.")):
            WheelFlat(**kw)


# ---------------------------------------------------------------------------- dipped joint
def test_dipped_joint_depth_and_slope():
    j = DippedJoint(position=21.0)
    assert j.depth == pytest.approx(3e-3)
    x = np.linspace(19.0, 23.0, 400_001)
    xi = j.xi(x)
    assert xi.max() == pytest.approx(3e-3, rel=1e-12)
    assert x[np.argmax(xi)] == pytest.approx(21.0, abs=1e-5)
    assert xi.min() >= 0.0
    out = (x < 20.7) | (x > 21.3)
    np.testing.assert_array_equal(xi[out], 0.0)
    # mean slope of each ramp 1:100; steepest π/2 · 1:100 mid-ramp
    assert (j.xi(21.0) - j.xi(20.7)) / 0.3 == pytest.approx(0.01, rel=1e-12)
    assert (j.xi(21.0) - j.xi(21.3)) / 0.3 == pytest.approx(0.01, rel=1e-12)
    assert np.max(np.abs(j.xi_slope(x))) == pytest.approx(j.max_slope, rel=1e-6)
    assert j.max_slope == pytest.approx(math.pi / 200)
    np.testing.assert_allclose(j.xi(42.0 - x), j.xi(x), atol=1e-18)  # symmetric about 21 m
    assert j.extent == pytest.approx((20.7, 21.3))


def test_dipped_joint_is_c1():
    j = DippedJoint(position=1.0, slope=0.01, half_length=0.3)
    h = 1e-7
    x = np.linspace(0.0, 2.0, 200_001)
    fd = (j.xi(x + h) - j.xi(x - h)) / (2 * h)
    # curvature <= D/2 (π/l)² = 0.16 /m: central-difference error <= ~1e-8
    np.testing.assert_allclose(fd, j.xi_slope(x), rtol=0, atol=1e-7)
    for edge in (0.7, 1.0, 1.3):  # ramp ends and apex: the slope is continuous (0)
        left, right = j.xi_slope(edge - 1e-9), j.xi_slope(edge + 1e-9)
        assert abs(left - right) < 1e-9 and abs(left) < 1e-9


def test_dipped_joint_validation():
    for kw, key in ((dict(position=float("nan")), "defect.position"),
                    (dict(position="mid"), "defect.position"),
                    (dict(position=1.0, slope=0.0), "defect.slope"),
                    (dict(position=1.0, slope=0.5), "defect.slope"),
                    (dict(position=1.0, half_length=-0.3), "defect.half_length")):
        with pytest.raises(ModelError, match=key.replace(".", r"\.")):
            DippedJoint(**kw)


# ---------------------------------------------------------------------------- hung sleepers
def test_hung_sleepers():
    assert HungSleepers().sleepers == (35,)
    h = HungSleepers(sleepers=[35, 36])
    assert h.sleepers == (35, 36) and not h.is_random
    s = h.ballast_scale(70)
    assert s.shape == (70,) and s.sum() == 68 and s[35] == 0.0 and s[36] == 0.0
    np.testing.assert_array_equal(ballast_scale(5, []), np.ones(5))
    np.testing.assert_array_equal(ballast_scale(5, np.array([0, 4])), [0, 1, 1, 1, 0])
    for bad in ([70], [-1], [3, 3], [1.5]):
        with pytest.raises(ModelError, match=r"defect\.sleepers"):
            ballast_scale(70, bad)
    for kw in (dict(sleepers=[]), dict(sleepers=[-2]), dict(sleepers=[1, 1]),
               dict(sleepers=[True]), dict(sleepers="35")):
        with pytest.raises(ModelError, match=r"defect\.sleepers"):
            HungSleepers(**kw)
    with pytest.raises(ModelError, match=r"defect\.count"):
        HungSleepers(count=0)
    with pytest.raises(ModelError, match=r"defect\.count"):
        HungSleepers(sleepers=(3,), count=1)


def test_hung_sleepers_random_draw():
    h = HungSleepers(count=2)
    assert h.is_random
    with pytest.raises(ModelError, match=r"defect\.sleepers"):
        h.ballast_scale(70)
    rng = np.random.default_rng(5)
    starts = []
    for _ in range(400):
        d = h.draw(rng, 70, first=25, last=44)
        assert len(d.sleepers) == 2 and d.sleepers[1] == d.sleepers[0] + 1
        assert 25 <= d.sleepers[0] and d.sleepers[1] <= 44
        starts.append(d.sleepers[0])
    assert set(starts) == set(range(25, 44))  # every start 25..43 drawn (P(miss) < 1e-8)
    # same seed, same draw
    a = HungSleepers(count=1).draw(np.random.default_rng(9), 70)
    b = HungSleepers(count=1).draw(np.random.default_rng(9), 70)
    assert a == b
    with pytest.raises(ModelError, match=r"defect\.count"):
        HungSleepers(count=5).draw(rng, 70, first=10, last=12)
    assert HungSleepers().draw(rng, 70) == HungSleepers()


# ---------------------------------------------------------------------------- phases
def test_phase_grid_and_sampling():
    np.testing.assert_allclose(phase_grid(0.6, 6), [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-15)
    g = phase_grid(0.6, 1000)
    assert g.min() == 0.0 and g.max() < 0.6
    np.testing.assert_allclose(np.diff(g), 0.6 / 1000)
    p = sample_phase(np.random.default_rng(1), 0.6, size=20_000)
    assert p.min() >= 0.0 and p.max() < 0.6
    # uniform: mean 0.3, sd 0.6/√12; the mean's standard error is 0.0012 (4σ bound)
    assert p.mean() == pytest.approx(0.3, abs=0.005)
    assert p.std() == pytest.approx(0.6 / math.sqrt(12), rel=0.02)
    assert sample_phase(np.random.default_rng(1), 0.6) == sample_phase(
        np.random.default_rng(1), 0.6)
    with pytest.raises(ModelError, match=r"track\.bay"):
        phase_grid(0.0, 3)
    with pytest.raises(ModelError, match="n"):
        phase_grid(0.6, 0)
    assert DEFECT_KINDS == ("wheel-flat", "dipped-joint", "hung-sleeper")
    assert WheelFlat.kind == "wheel-flat" and DippedJoint.kind == "dipped-joint"
    assert HungSleepers.kind == "hung-sleeper"
