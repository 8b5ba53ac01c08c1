"""The per-launch origin of f32 kernels on co-moving tracks (taichi_rail.kernels.origin):
the kernel's local time and profile coordinate name the same track point, the wheel flats'
phase keeps its sign and its value modulo the period, the recorded range and the kept
history move with the step origin, and a launch covers at most LAUNCH_DISTANCE."""

from __future__ import annotations

import numpy as np
import pytest

from taichi_rail.kernels.contract import ExcitationData, KernelScalars, RecordData
from taichi_rail.kernels.origin import LAUNCH_DISTANCE, launch_steps, rebase

DT, SPEED, INV_DX, X0 = 3.3e-4, 40.0, 20.0, 7.25
WHEEL_X = np.array([0.0, -6.0])
EVERY = 10


def _scalars(first: int, count: int) -> KernelScalars:
    return KernelScalars(first=first, count=count, dt=DT, x0=X0, speed=SPEED,
                         inv_dx=INV_DX, c_H=1e11, record_from=5000, record_to=90000,
                         level=3000.0, every=EVERY, n_keep=2)


def _groups(n_points: int = 40000, period: float = 2.9):
    rng = np.random.default_rng(1)
    profile = rng.standard_normal((1, n_points, 2))
    phase = np.array([[[0.4, 1.7], [0.0, 0.0]]])  # (R / L, n_w, L): wheel 1 has no flat
    shape = np.zeros((2, 5))
    shape[0] = (0.09, 1e-3, period, 0.0, 0.4)
    records = RecordData(stats=np.zeros((1, 2, 11, 2)), track=np.zeros((1, 2, 2)),
                         history=np.arange(2 * 9000 * 2, dtype=float).reshape(2, 9000, 2))
    return ExcitationData(profile=profile, flat_phase=phase, flat_shape=shape), records


@pytest.mark.parametrize("first", [0, 1, 9, 10, 11, 63_007])
def test_the_local_launch_names_the_same_track_points(first):
    count = 2000
    excitation, records = _groups()
    local, moved, kept = rebase(_scalars(first, count), WHEEL_X, excitation, records)
    s0 = first - local.first
    assert s0 % EVERY == 0 and 0 <= s0 <= first
    assert local.first >= 1 or first == 0  # a local step 0 is the run's first
    assert (local.record_from, local.record_to) == (5000 - s0, 90000 - s0)
    shift = SPEED * s0 * DT
    i0 = round((X0 + shift - local.x0) * INV_DX)
    assert i0 >= 0
    n = moved.profile.shape[1]
    np.testing.assert_array_equal(moved.profile, excitation.profile[:, i0:i0 + n])
    for s in (first, first + count // 2, first + count):  # every wheel, in the slice
        for wx in WHEEL_X:
            g = (X0 + SPEED * s * DT + wx) * INV_DX
            g_local = (local.x0 + SPEED * (s - s0) * DT + wx) * INV_DX
            assert g_local + i0 == pytest.approx(g, abs=1e-8)
            assert 1.0 <= g_local <= moved.profile.shape[1] - 3
    # the flat: c t - phase keeps its sign and its value modulo the period
    period = excitation.flat_shape[0, 2]
    for s in (first, first + count):
        x = SPEED * s * DT - excitation.flat_phase[0, 0, :]
        x_local = SPEED * (s - s0) * DT - moved.flat_phase[0, 0, :]
        np.testing.assert_array_equal(x >= 0.0, x_local >= 0.0)
        np.testing.assert_allclose(np.mod(x_local, period), np.mod(x, period), atol=1e-9)
    # the wheel without a flat keeps phase - shift
    np.testing.assert_allclose(moved.flat_phase[0, 1, :], -shift)
    # the history is the host's, from sample s0 / every on
    assert np.shares_memory(kept.history, records.history)
    np.testing.assert_array_equal(kept.history, records.history[:, s0 // EVERY:, :])


def test_past_the_last_kept_sample_nothing_is_kept():
    excitation, records = _groups()
    first = 9000 * EVERY + 25
    local, _, kept = rebase(_scalars(first, 100), WHEEL_X, excitation, records)
    assert local.n_keep == 0 and kept.history is records.history


def test_a_launch_covers_at_most_the_launch_distance():
    steps = launch_steps(_scalars(0, 10**6))
    assert steps * SPEED * DT <= LAUNCH_DISTANCE < (steps + 1) * SPEED * DT
    slow = KernelScalars(**{**_scalars(0, 10**6).__dict__, "speed": 1e-3})
    assert launch_steps(slow) * 1e-3 * DT <= LAUNCH_DISTANCE
    still = KernelScalars(**{**_scalars(0, 123).__dict__, "speed": 0.0})
    assert launch_steps(still) == 123
