"""Newmark's implicit step (:class:`taichi_rail.integrators.Newmark`): independent checks.

* convergence order on a linear problem with a closed form (the linearised loco on the
  rigid track in free vibration about its static state, against the matrix exponential);
* kernel against the numpy reference of the same method (banded tracks; the fixed meshes in
  ``test_fe_time_domain.py``, the beam in ``test_beam_time_domain.py``);
* realisations bitwise independent of the chunk size (Newton stops per realisation);
* on the beam, the accuracy step against RK4 at its stability step on the same profiles
  (nonlinear Hertz, ``fra-fryba`` and a rough ``fra`` with loss of contact);
* a wheel-flat impact over a sleeper on ``fe-discrete`` against RK4 at a fine step.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from ensembles.case_plan import plan_case
from ensembles.chunks import run_case
from ensembles.spec import load_campaign
from taichi_rail import kernels, reference
from taichi_rail.integrators import Newmark
from tests.exact.free_vibration import free_vibration


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def test_convergence_order_on_a_linear_oscillator():
    """Second order: the fitted slope of log error against log dt is 2 within 0.1 over dt =
    2e-4 ... 2.5e-5 s (omega dt = 0.15 ... 0.02 for the loco's wheel on its Hertz spring,
    720 rad/s, over 0.05 s: 6 periods), and the kernel equals the numpy reference to 1e-9
    of the motion."""
    dts = np.array([2e-4, 1e-4, 5e-5, 2.5e-5])
    errors = []
    for dt in dts:
        y, exact = free_vibration("newmark", dt, 0.05, kernels.advance)
        errors.append(np.max(np.abs(y - exact)))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1), (slope, errors)
    y_ref, _ = free_vibration("newmark", dts[1], 0.05, reference.advance)
    y_ker, exact = free_vibration("newmark", dts[1], 0.05, kernels.advance)
    assert np.max(np.abs(y_ker - y_ref)) < 1e-9 * np.max(np.abs(exact))


def test_one_step_matrix_is_unconditionally_stable():
    """The linear step's spectral radius stays <= 1 however large omega dt (A-stable), and
    equals 1 without damping (no numerical dissipation)."""
    integ = Newmark()
    for zeta in (0.0, 0.05, 0.5):
        for h in (0.1, 1.0, 10.0, 1e3):
            Ak, Ac = np.array([[1.0]]), np.array([[2.0 * zeta]])
            rho = np.max(np.abs(np.linalg.eigvals(integ.one_step_matrix(Ak, Ac, h))))
            assert rho <= 1.0 + 1e-12
            if zeta == 0.0:
                assert rho == pytest.approx(1.0, abs=1e-12)


def _beam_case(psd: str, track_class: int, *, integrator: str = "auto", dt="auto",
               size: int = 6, chunk: int = 6, distance: float = 110.0, warmup: float = 40.0,
               speed: float = 40.0):
    dt_line = "" if dt == "auto" else f"dt = {dt}\n"
    text = f"""
[campaign]
name = "beam-newmark"
seed = 3
[vehicle]
preset = "bogie-ch5"
[track]
model = "beam-fd"
[contact]
model = "hertz"
c_H = 93.0e9
[irregularity]
psd = "{psd}"
track_class = {track_class}
[run]
speed = {speed}
distance = {distance}
warmup = {warmup}
integrator = "{integrator}"
{dt_line}[ensemble]
size = {size}
chunk = {chunk}
"""
    return load_campaign(text).cases[0]


def _run(case):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="case .* recording window")
        return run_case(case, 3)


def test_auto_is_newmark_on_the_beam_and_its_step_is_the_contact_rule():
    case = _beam_case("fra-fryba", 4)
    assert case.run.integrator == "newmark"
    plan = plan_case(case)
    choice = plan.step_choice
    assert choice.reason == "contact" and plan.dt == choice.dt
    # the bogie's contact resonance on the beam, about 1.1 kHz: omega_c dt = 1
    assert 900.0 < choice.contact_frequency < 1300.0
    assert plan.dt == pytest.approx(1.0 / (2 * math.pi * choice.contact_frequency))


def test_chunks_do_not_change_newmark_results():
    """Newton stops per realisation, so a realisation's numbers do not depend on the others
    of its pack: chunks of 6 and of 4 + 2 give the same bits (rough fra, class 1: wheels
    lose contact, so the realisations need different numbers of Newton iterations)."""
    a = _run(_beam_case("fra", 1, distance=60.0, warmup=20.0))
    b = _run(_beam_case("fra", 1, distance=60.0, warmup=20.0, chunk=4))
    assert np.any(a.summaries["loss_of_contact_time"] > 0)
    for key in a.summaries:
        np.testing.assert_array_equal(a.summaries[key], b.summaries[key], err_msg=key)


@pytest.mark.parametrize(("psd", "track_class"), [("fra-fryba", 4), ("fra", 1)])
def test_beam_newmark_matches_rk4_on_the_same_profiles(psd, track_class):
    """bogie-ch5 on beam-fd at 40 m/s, nonlinear Hertz, 6 realisations of a 70 m window:
    the pooled sigma_P and the mean of the maxima from the accuracy step (1.46e-4 s) within
    1 % and 2 % of RK4 at its stability step (1.79e-5 s, 8x the steps); rough fra (class 1)
    loses contact. The statistics are those of the same profiles, so the tolerances bound
    the integration error alone (measured: 0.01 % and 0.001 % on fra-fryba)."""
    new = _run(_beam_case(psd, track_class))
    old = _run(_beam_case(psd, track_class, integrator="rk4"))
    assert new.dt > 5.0 * old.dt
    assert not new.unstable.any() and not old.unstable.any()
    sig_new = np.sqrt(np.mean(new.summaries["rms"] ** 2, axis=0))
    sig_old = np.sqrt(np.mean(old.summaries["rms"] ** 2, axis=0))
    np.testing.assert_allclose(sig_new, sig_old, rtol=1e-2)
    np.testing.assert_allclose(new.summaries["max"].mean(axis=0),
                               old.summaries["max"].mean(axis=0), rtol=2e-2)
    if psd == "fra":
        assert np.all(old.summaries["loss_of_contact_time"].sum(axis=0) > 0)


def _flat_case(integrator: str, dt="auto"):
    text = """
[campaign]
name = "flat-over-sleeper"
seed = 63
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
[contact]
model = "hertz"
c_H = 1.0e11
[irregularity]
psd = "none"
[[defect]]
kind = "wheel-flat"
wheel = 0
length = 0.09
depth = 0.00093
radius = 0.40
phase = 0.0
[run]
speed = 40.0
distance = 11.0
warmup = 7.0
integrator = "INTEG"
DT
[ensemble]
size = 1
chunk = 1
"""
    text = text.replace("INTEG", integrator).replace("DT", "" if dt == "auto" else f"dt = {dt}")
    return load_campaign(text).cases[0]


def test_wheel_flat_peak_over_a_sleeper_matches_fine_rk4():
    """The 90 mm flat's first impact over a sleeper at 40 m/s on fe-discrete: the peak
    contact force of the accuracy step (the contact rule on discrete supports, 3.8e-5 s)
    within 1 % of RK4 at 1e-5 s (a third of its stability step; measured within 0.33 % over
    the 12 phases of ch6_wheel_flat's grid, benchmarks/README.md)."""
    new = _run(_flat_case("auto"))
    fine = _run(_flat_case("rk4", 1e-5))
    assert new.summaries["max"][0, 0] == pytest.approx(fine.summaries["max"][0, 0], rel=1e-2)
    assert fine.summaries["max"][0, 0] > 1.5 * new.static[0]  # an impact, not a ripple


def test_numpy_newton_stops_per_realisation():
    """The numpy twin of the kernel's Newton: a realisation already converged is left
    alone while another iterates (the same rule the kernel applies per lane)."""
    integ = Newmark()
    F = np.array([[1e-9, 2e-10], [2e-10, 1e-9]])
    c_H = 1e11

    def law(d):
        return c_H * np.maximum(d, 0.0) ** 1.5

    def slope(d):
        return 1.5 * c_H * np.sqrt(np.maximum(d, 0.0))

    scale = np.full(2, 1e5)
    d0 = np.array([[1e-4, 1e-4], [3e-4, -1e-4]])
    P = integ.newton(d0, F, np.zeros((2, 2)), law, slope, scale)
    d = d0 - P @ F.T
    np.testing.assert_allclose(P, law(d), rtol=0, atol=1e-9 * 1e5)
    assert P[1, 1] == 0.0  # lost contact: exactly zero
    one = integ.newton(d0[:1], F, np.zeros((1, 2)), law, slope, scale)
    np.testing.assert_array_equal(one, P[:1])


def test_rk4_and_zhai_stay_selectable_at_their_stability_step():
    case = _beam_case("fra-fryba", 4, integrator="rk4")
    plan = plan_case(case)
    assert plan.step_choice is None and plan.dt == pytest.approx(1.79e-5, rel=0.01)
    zhai = plan_case(dataclasses.replace(case, run=dataclasses.replace(case.run,
                                                                       integrator="zhai")))
    assert zhai.dt < plan.dt


def test_newton_that_does_not_converge_is_flagged():
    """A Newton stopped before convergence (one iteration allowed, on nonlinear Hertz) gives
    the realisation :data:`NOT_CONVERGED_FORCE`, which sends its state beyond
    ``RUNAWAY_DISPLACEMENT``: every realisation is flagged unstable, in the kernel and in the
    numpy twin; with the default iterations none is."""
    from taichi_rail.integrators import NOT_CONVERGED_FORCE

    stopped = Newmark(max_iterations=1)

    def advance(model, integrator, *args, **kwargs):
        kernels.advance(model, stopped, *args, **kwargs)

    case = _beam_case("fra-fryba", 4, size=3, chunk=3, distance=10.0, warmup=2.0)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="case .* recording window")
        bad = run_case(case, 3, advance=advance)
    assert bad.unstable.all()
    assert not _run(case).unstable.any()
    d0 = np.array([[3e-4, 3e-4]])
    F = np.array([[1e-9, 2e-10], [2e-10, 1e-9]])
    P = stopped.newton(d0, F, np.zeros((1, 2)), lambda d: 1e11 * np.maximum(d, 0) ** 1.5,
                       lambda d: 1.5e11 * np.sqrt(np.maximum(d, 0)), np.full(2, 1e5))
    assert np.all(P == NOT_CONVERGED_FORCE)


def test_a_user_step_is_taken_and_a_coarse_one_warned_about():
    """``newmark`` with a given dt: taken as it is (no stability bound), a warning naming the
    accuracy step above twice it, and one clear error for a step that is not > 0."""
    from taichi_rail.errors import ModelError

    fine = plan_case(_beam_case("fra-fryba", 4, dt=1e-4))
    assert fine.dt == 1e-4
    with pytest.warns(UserWarning, match="accuracy step"):
        assert plan_case(_beam_case("fra-fryba", 4, dt=1e-3)).dt == 1e-3
    case = _beam_case("fra-fryba", 4)
    bad = dataclasses.replace(case, run=dataclasses.replace(case.run, dt=-1.0))
    with pytest.raises(ModelError, match="run.dt"):
        plan_case(bad)
