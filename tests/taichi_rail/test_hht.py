"""HHT-α (:mod:`taichi_rail.hht`), the second implicit integrator, as a module of its own.

* ``alpha = 0`` is Newmark's average acceleration: the same operators (one cache entry) and
  the same numpy results, bit for bit, on a nonlinear case;
* second order on a linear problem with a closed form (the linearised loco on the rigid
  track in free vibration, against the matrix exponential), kernel and reference;
* numerical damping of the unresolved modes: the one-step matrix's spectral radius tends to
  ``(1 + alpha) / (1 - alpha)`` (Hilber, Hughes & Taylor 1977), where Newmark's stays 1,
  and a time-domain run damps the wheel's Hertz mode at ``omega dt = 30`` that Newmark
  keeps;
* the Taichi kernel against the numpy reference (nonlinear Hertz, Newton every step).

HHT-α is not in the campaign contract (docs/campaign.md): a fixture registers it in
``INTEGRATORS`` for the tests that ask for it by name and removes it after.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from taichi_rail import HertzContact, System, implicit, kernels, reference, vehicle_preset
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.hht import HHTAlpha
from taichi_rail.integrators import INTEGRATORS, Newmark, linearised_matrices
from taichi_rail.records import Records
from taichi_rail.system import assemble
from taichi_rail.tracks import RigidTrack
from tests.exact.free_vibration import free_vibration
from tests.taichi_rail.test_kernels import TRACKS, _compare, _records, _setup


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


@pytest.fixture
def hht_registered():
    """``HHTAlpha(alpha=-0.1)`` as ``INTEGRATORS["hht-alpha"]`` for one test, removed after
    (whatever was there before is put back)."""
    integ = HHTAlpha(alpha=-0.1)
    before = INTEGRATORS.get(integ.name)
    INTEGRATORS[integ.name] = integ
    yield integ
    if before is None:
        del INTEGRATORS[integ.name]
    else:
        INTEGRATORS[integ.name] = before


def test_parameters_follow_alpha_and_are_checked():
    integ = HHTAlpha(alpha=-0.1)
    assert integ.beta == pytest.approx(1.1**2 / 4, rel=1e-15)
    assert integ.gamma == pytest.approx(0.6, rel=1e-15)
    assert integ.implicit and integ.order == 2
    dt = 1e-4
    c_v, c_d = integ.operator_coefficients(dt)
    assert c_v == pytest.approx(0.9 * 0.6 * dt, rel=1e-15)
    assert c_d == pytest.approx(0.9 * 1.1**2 / 4 * dt * dt, rel=1e-15)
    for bad in (0.01, -0.34):
        with pytest.raises(ValueError):
            HHTAlpha(alpha=bad)


# --- (a) alpha = 0 is Newmark ---

def test_alpha_zero_is_newmark_bit_for_bit():
    """On the flat wagon over discrete masses with a rough profile (nonlinear Hertz, Newton
    every step), 600 steps: the same operators object and every state and record array
    equal (the formulas coincide at alpha = 0: ``1 * x - 0 * r`` is ``x``)."""
    newmark, hht0 = Newmark(), HHTAlpha(alpha=0.0)
    assert (hht0.beta, hht0.gamma) == (newmark.beta, newmark.gamma)
    steps = 600
    model, dt, grid, state = _setup("flat-wagon", TRACKS["masses"], steps=steps, R=3)
    assert hht0.operator_coefficients(dt) == newmark.operator_coefficients(dt)
    assert implicit.operators(model, hht0, dt) is implicit.operators(model, newmark, dt)
    Ak, Ac = np.array([[4.0, -1.0], [-1.0, 2.0]]), np.array([[0.3, 0.0], [0.0, 0.1]])
    np.testing.assert_array_equal(hht0.one_step_matrix(Ak, Ac, 0.3),
                                  newmark.one_step_matrix(Ak, Ac, 0.3))
    out = []
    for integ in (newmark, hht0):
        st, rec = state.copy(), _records(3, model, steps)
        reference.advance(model, integ, st, rec, grid, steps=steps, dt=dt)
        out.append((st, rec))
    (s1, r1), (s2, r2) = out
    for name in ("y", "v", "a_prev", "force"):
        np.testing.assert_array_equal(getattr(s2, name), getattr(s1, name), err_msg=name)
    np.testing.assert_array_equal(r2.stats, r1.stats)
    np.testing.assert_array_equal(r2.history, r1.history)
    assert np.max(np.abs(s1.force - model.static_loads)) > 1e-3 * np.max(model.static_loads)


# --- (b) second order ---

ORDER_DTS = np.array([2e-4, 1e-4, 5e-5, 2.5e-5])
"""omega dt = 0.17 ... 0.02 for the loco's wheel on its Hertz spring (852 rad/s), over 0.05 s
(7 periods of it)."""


def test_second_order_on_a_linear_oscillator():
    """The fitted slope of log error against log dt is 2 within 0.1 (measured with the
    numpy reference: 2.023 at alpha = -0.1, 2.028 at alpha = -0.3; Newmark 2.016); the error
    is larger than Newmark's at the same dt (alpha enters the error constant: 2.70e-5 and
    3.23e-5 against 2.13e-5 m at dt = 1e-4 s) and below 3e-3 of the motion at the finest
    step (1.4e-3 and 1.7e-3)."""
    for alpha in (-0.1, -0.3):
        integ = HHTAlpha(alpha=alpha)
        errors, scale = [], 0.0
        for dt in ORDER_DTS:
            y, exact = free_vibration(integ, dt, 0.05, reference.advance)
            errors.append(np.max(np.abs(y - exact)))
            scale = max(scale, np.max(np.abs(exact)))
        slope = np.polyfit(np.log(ORDER_DTS), np.log(errors), 1)[0]
        assert slope == pytest.approx(2.0, abs=0.1), (alpha, slope, errors)
        y_nm, exact = free_vibration(Newmark(), ORDER_DTS[1], 0.05, reference.advance)
        assert errors[1] > np.max(np.abs(y_nm - exact))
        assert errors[-1] < 3e-3 * scale


# --- (c) numerical damping ---

def _radius(integ, h: float, zeta: float = 0.0) -> float:
    G = integ.one_step_matrix(np.array([[1.0]]), np.array([[2.0 * zeta]]), h)
    return float(np.max(np.abs(np.linalg.eigvals(G))))


@pytest.mark.parametrize("alpha", [-0.05, -0.1, -1.0 / 3.0])
def test_spectral_radius_tends_to_the_hht_limit(alpha):
    """Undamped oscillator, ``h = omega dt``: the radius is 1 - O(h³) at small h, at most 1
    everywhere (A-stable; also at damping ratios 0.05 and 0.5) and ``(1 + alpha) / (1 -
    alpha)`` within 1e-3 at h = 1e6 (measured 0.904762, 0.818182, 0.500078 for alpha =
    -0.05, -0.1, -1/3; at -1/3 the approach is slow, 0.5017 at h = 1e4); Newmark's stays
    1."""
    integ, newmark = HHTAlpha(alpha=alpha), Newmark()
    limit = (1.0 + alpha) / (1.0 - alpha)
    assert _radius(integ, 1e-2) == pytest.approx(1.0, abs=1e-6)
    for h in (0.1, 1.0, 10.0, 1e2, 1e3, 1e4, 1e6):
        assert _radius(integ, h) <= 1.0 + 1e-12
        assert _radius(newmark, h) == pytest.approx(1.0, abs=1e-12)
        for zeta in (0.05, 0.5):
            assert _radius(integ, h, zeta) <= 1.0 + 1e-12
    assert _radius(integ, 1e6) == pytest.approx(limit, abs=1e-3)
    assert _radius(integ, 1.0) < 1.0 - 1e-4


def _high_mode_decay(integ, dt: float, steps: int) -> float:
    """The per-step factor by which the loco-2dof's stiff mode (the wheel on its Hertz
    spring, 862 rad/s, on the rigid track, linear Hertz) shrinks in ``steps`` numpy
    reference steps of ``dt`` [s], released from the static state with that mode alone
    displaced: the modulus of the roots of the two-term recurrence ``eta_k+1 = c1 eta_k +
    c0 eta_k-1`` fitted by least squares to its modal coordinate ``eta`` (from the undamped
    modes of the linearised system) after the first 4 steps (the sampled ``|eta_k|`` beats
    with the discrete phase, so a ratio of two samples is not the decay)."""
    system = System(vehicle_preset("loco-2dof"), RigidTrack(), HertzContact(linear=True), 40.0)
    model = build_model(system)
    M, _, K = linearised_matrices(assemble(system))
    w2, Phi = scipy.linalg.eigh(K, M)
    high = int(np.argmax(w2))
    rest = EnsembleState.at_rest(model, np.zeros((1, model.n_w)))
    state = rest.copy()
    state.y[0] += 1e-4 * Phi[:, high] / np.max(np.abs(Phi[:, high]))
    state.force[...] = model.contact_force(model.compression(state.y,
                                                             np.zeros((1, model.n_w))))
    grid = ProfileGrid(np.zeros((1, int(40.0 * dt * steps / 0.5) + 16)), 0.5, 2.0)
    inv = np.linalg.inv(Phi)
    eta = []
    for _ in range(steps):
        reference.advance(model, integ, state, Records.empty(1, model.n_w), grid, steps=1,
                          dt=dt)
        eta.append((inv @ (state.y[0] - rest.y[0]))[high])
    e = np.array(eta[4:])
    c, *_ = np.linalg.lstsq(np.stack([e[1:-1], e[:-2]], axis=1), e[2:], rcond=None)
    return float(np.max(np.abs(np.roots([1.0, -c[0], -c[1]]))))


def test_hht_damps_the_unresolved_hertz_mode_that_newmark_keeps():
    """At ``omega dt = 30`` (dt = 3.48e-2 s for the 862 rad/s mode, damping ratio 4e-4),
    over 40 steps: HHT with alpha = -0.1 shrinks the mode by 0.8206 per step (measured;
    its undamped one-step radius at h = 30 is 0.8206, the limit (1 + alpha) / (1 - alpha)
    = 0.8182), Newmark by 0.99994 (the mode's own damping through the trapezoidal rule,
    ``1 - 4 zeta / h``)."""
    dt = 30.0 / 861.6
    hht_alpha = HHTAlpha(alpha=-0.1)
    hht = _high_mode_decay(hht_alpha, dt, 40)
    newmark = _high_mode_decay(Newmark(), dt, 40)
    assert hht == pytest.approx(_radius(hht_alpha, 30.0), abs=2e-3), hht
    assert hht == pytest.approx(0.9 / 1.1, abs=0.01), hht
    assert newmark > 0.9995, newmark


# --- (d) the kernel against the numpy reference ---

def test_kernel_matches_reference(hht_registered):
    """The flat wagon over discrete masses, rough profile, nonlinear Hertz, 2000 steps of the
    explicit step, by name through ``INTEGRATORS``: states to 1e-9 of their scale, records
    to rel 1e-9 (test_kernels._compare; measured 3.6e-14 in y, 1.8e-12 in v)."""
    steps = 2000
    model, dt, grid, state = _setup("flat-wagon", TRACKS["masses"], steps=steps)
    _compare(model, hht_registered.name, dt, grid, state, steps)


def test_kernel_order_and_reference_on_the_oscillator():
    """The kernel's own order on the free vibration (slope 2 within 0.1; measured 2.023,
    as the reference), its state equal to the reference's to 1e-9 of the motion (measured
    2.3e-11) and apart from Newmark's by more than 1e-3 of it (measured 4.7e-3: the HHT
    terms are in the kernel's step)."""
    integ = HHTAlpha(alpha=-0.1)
    errors = []
    for dt in ORDER_DTS:
        y, exact = free_vibration(integ, dt, 0.05, kernels.advance)
        errors.append(np.max(np.abs(y - exact)))
    slope = np.polyfit(np.log(ORDER_DTS), np.log(errors), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1), (slope, errors)
    y_ref, _ = free_vibration(integ, ORDER_DTS[1], 0.05, reference.advance)
    y_ker, exact = free_vibration(integ, ORDER_DTS[1], 0.05, kernels.advance)
    assert np.max(np.abs(y_ker - y_ref)) < 1e-9 * np.max(np.abs(exact))
    y_nm, _ = free_vibration(Newmark(), ORDER_DTS[1], 0.05, reference.advance)
    assert np.max(np.abs(y_ker - y_nm)) > 1e-3 * np.max(np.abs(exact))


def test_kernel_matches_reference_on_a_fixed_mesh():
    """bogie-ch6 on fe-discrete (thesis mesh, pads and ballast that lift off), nonlinear
    Hertz, a wheel flat whose impact (loss of contact and recovery) falls inside 400 steps
    of the explicit step, HHT-α with alpha = -0.1: the start of the step's forces are the
    mesh's (nonlinear supports in ``f``, the contact force where the wheel is at ``t``).
    States to 1e-9 of the whole state's scale, records to 1e-9 of each column's
    (tests/taichi_rail/test_fe_time_domain.py, which compares Newmark's the same way)."""
    from taichi_rail import fixed_mesh_model
    from taichi_rail.integrators import stable_dt_for
    from taichi_rail.tracks.fe_discrete import THESIS_MESH, FEDiscreteTrack
    from tests.taichi_rail.test_fe_time_domain import STATIC, _at_rest, _bogie_model, _grid

    model = _bogie_model(FEDiscreteTrack(**THESIS_MESH, lift_off=True))
    dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
    steps = 400
    shape = np.zeros((2, 3))
    shape[0] = (0.09, 0.00093, 2 * np.pi * 0.40)
    base = _grid(2, 4.0, 1.0)
    prof = ProfileGrid(base.values, base.dx, base.x0, np.array([[0.05, 0.0], [0.15, 0.0]]),
                       shape)
    st0 = _at_rest(model, 2, profiles=prof)
    integ = HHTAlpha(alpha=-0.1)
    out = []
    for adv in (kernels.advance, reference.advance):
        st = st0.copy()
        rec = Records.empty(2, model.n_w, n_track=model.n_track_stats, histories=2,
                            n_hist=steps // 5, every=5)
        adv(model, integ, st, rec, prof, steps=steps, dt=dt)
        out.append((st, rec))
    (sk, rk), (sr, rr) = out
    for a, b in ((sk.y, sr.y), (sk.v, sr.v)):
        assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(b))
    for a, b in ((sk.force, sr.force), (rk.history, rr.history), (rk.track, rr.track),
                 (rk.stats, rr.stats)):
        scale = np.maximum(np.max(np.abs(b), axis=tuple(range(b.ndim - 1)), keepdims=True),
                           1e-300)
        assert np.max(np.abs(a - b) / scale) < 1e-9
    assert np.all(rk.stats[:, 0, 5] > 0.0)  # LOSS: the flat made the wheel lose contact
    assert np.all(rk.stats[:, 0, 3] > 2.0 * STATIC)  # and the impact followed
