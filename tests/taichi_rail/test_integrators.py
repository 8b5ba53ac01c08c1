"""Integrators: convergence orders, stability limits, dt choice and the Taichi backend."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from taichi_rail import HertzContact, System, assemble, vehicle_preset
from taichi_rail.co_moving_model import EnsembleState, ProfileGrid, build_model
from taichi_rail.errors import ModelError
from taichi_rail.integrators import (
    INTEGRATORS,
    amplification_matrix,
    check_dt,
    max_frequency,
    quoted_bound,
    spectral_radius,
    stable_dt,
    step_bound,
    system_step_bound,
)
from taichi_rail.records import Records
from taichi_rail.reference import advance
from taichi_rail.tracks import DiscreteMassTrack, RigidTrack

PRESETS = ["loco-2dof", "coach-2dof", "flat-wagon", "bogie-ch5", "bogie-ch6", "class-181",
           "mark3-coach"]


def _free_vibration_error(integrator: str, dt: float, T: float = 0.05) -> float:
    """Max displacement error at time T of free vibration of linear-Hertz loco-2dof on a rigid
    smooth track started 1 mm off equilibrium, against expm of the exact state matrix."""
    system = System(vehicle_preset("loco-2dof"), RigidTrack(), HertzContact(linear=True), 40.0)
    model = build_model(system)
    grid = ProfileGrid(np.zeros((1, 6)), 1e4, 2e4)
    state = EnsembleState.at_rest(model, np.zeros((1, model.n_w)))
    y_eq = state.y.copy()
    state.y += np.array([[1e-3, -1e-3]])
    state.force[...] = model.contact_force(model.compression(state.y, np.zeros((1, 1))))
    steps = round(T / dt)
    advance(model, integrator, state, Records.empty(1, model.n_w), grid, steps=steps, dt=dt)
    M, C, K, _, _ = assemble(system).monolithic()
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    z = scipy.linalg.expm(A * steps * dt) @ np.concatenate([[1e-3, -1e-3], np.zeros(n)])
    return float(np.max(np.abs(state.y[0] - y_eq[0] - z[:n])))


@pytest.mark.parametrize(("integrator", "order"), [("rk4", 4), ("zhai", 2)])
def test_convergence_order(integrator, order):
    # omega_max = 852 rad/s: dt from 2e-4 (omega dt = 0.17) down to 2.5e-5 stays in the
    # asymptotic range and far above round-off (errors 1e-6 ... 1e-11 m of a 1 mm motion).
    dts = 2e-4 / 2.0 ** np.arange(4)
    errors = [_free_vibration_error(integrator, dt) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    # +-0.3 on the fitted slope: the pre-asymptotic terms move it by < 0.1 in this range.
    assert abs(slope - order) < 0.3, (slope, errors)


def _oscillator_radius(integrator: str, h: float, zeta: float = 0.0) -> float:
    M, C, K = np.eye(1), np.array([[2.0 * zeta]]), np.eye(1)
    G = amplification_matrix(M, C, K, integrator, h)
    return float(np.max(np.abs(np.linalg.eigvals(G))))


@pytest.mark.parametrize("name", ["rk4", "zhai"])
def test_stated_limit_is_the_undamped_stability_edge(name):
    limit = INTEGRATORS[name].limit
    # RK4's stated 2.785 is its real-axis edge, below the imaginary-axis edge 2 sqrt 2, so an
    # undamped mode is still stable there; Zhai's 2.0 is where its radius reaches 1.
    assert _oscillator_radius(name, 0.999 * limit) <= 1.0 + 1e-12
    edge = 2.0 * np.sqrt(2.0) if name == "rk4" else 2.0
    assert _oscillator_radius(name, 1.01 * edge) > 1.0 + 1e-6


@pytest.mark.parametrize("h", [0.1, 0.7, 1.3, 1.9, 1.999])
def test_zhai_is_non_dissipative_below_its_limit(h):
    # the characteristic polynomial -l (l² - (2 - h²) l + 1) has roots on the unit circle
    assert _oscillator_radius("zhai", h) == pytest.approx(1.0, abs=1e-9)


def test_zhai_limit_shrinks_with_damping():
    # measured edges (module docstring): 1.81 at zeta 0.05, 1.35 at 0.2
    for zeta, edge in [(0.05, 1.81), (0.2, 1.354)]:
        assert _oscillator_radius("zhai", 0.99 * edge, zeta) <= 1.0 + 1e-12
        assert _oscillator_radius("zhai", 1.01 * edge, zeta) > 1.0


@pytest.mark.parametrize("track", [RigidTrack(), DiscreteMassTrack()], ids=["rigid", "masses"])
@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("integrator", ["rk4", "zhai"])
def test_auto_dt_is_stable_for_the_damped_linearised_system(preset, track, integrator):
    lin = assemble(System(vehicle_preset(preset), track, HertzContact(), 40.0))
    dt = stable_dt(lin, integrator)
    assert spectral_radius(lin, integrator, dt) <= 1.0 + 1e-12
    # under twice the static load (k_H x 2^(1/3)) it is still stable
    stiff = type(lin)(lin.vehicle, lin.track, lin.k_H * 2.0 ** (1 / 3), lin.static_loads,
                      lin.delays, lin.speed)
    assert spectral_radius(stiff, integrator, dt) <= 1.0 + 1e-12


def test_max_frequency_is_the_generalised_eigenvalue():
    lin = assemble(System(vehicle_preset("loco-2dof"), RigidTrack(), HertzContact(), 40.0))
    M, _, K, _, _ = lin.monolithic()
    w = np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    assert max_frequency(lin) == pytest.approx(w, rel=1e-12)


def test_check_dt_refuses_unstable_steps_naming_the_bound():
    lin = assemble(System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(),
                          40.0))
    bound = INTEGRATORS["rk4"].limit / max_frequency(lin)
    assert check_dt(0.9 * bound, lin, "rk4") == pytest.approx(0.9 * bound)
    with pytest.raises(ModelError) as err:
        check_dt(1.1 * bound, lin, "rk4")
    assert err.value.key == "run.dt"
    assert f"dt <= {quoted_bound(bound)} s" in str(err.value)
    with pytest.raises(ModelError):
        check_dt(-1.0, lin, "zhai")


def test_importing_the_package_does_not_import_taichi():
    code = ("import sys, taichi_rail, taichi_rail.kernels, taichi_rail.reference, "
            "ensembles.runner; print('taichi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_backend_initialises_once():
    code = """
from taichi_rail import backend
a = backend.init("cpu", 1)
assert backend.init("cpu", 1) is a
assert a.resolved == "x64"
if backend._family("auto") == "cpu":
    assert backend.init("auto", 1) is a  # auto selects the CPU here: same settings
try:
    backend.init("cpu", 2)
except backend.BackendError as e:
    print("refused:", e)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "refused:" in out.stdout and "threads=2" in out.stdout
    assert "[Taichi]" not in out.stdout  # Taichi's banner goes to stderr


# --- the damped stability bound (a Zhai step between the damped and the undamped
# limit was accepted, and nonlinear runs there gave sigma_P of 318 kN instead of 655 N) ---

@pytest.mark.parametrize(("zeta", "edge"), [(0.0, 2.0), (0.05, 1.81), (0.2, 1.354),
                                            (0.5, 0.8284)])
def test_zhai_mode_limit_is_the_oscillators_edge(zeta, edge):
    lam = np.array([complex(-zeta, np.sqrt(1.0 - zeta**2))])
    h = float(INTEGRATORS["zhai"].mode_limits(lam)[0])
    # edges of the one-step matrix measured independently by amplification_matrix (to the
    # digits quoted: the test above); the bisection itself is to 1e-12
    assert h == pytest.approx(edge, rel=2e-3)
    assert _oscillator_radius("zhai", 0.999 * h, zeta) <= 1.0 + 1e-9
    assert _oscillator_radius("zhai", 1.001 * h, zeta) > 1.0 + 1e-9


def test_rk4_mode_limits_are_the_edges_of_its_region():
    lam = np.array([-1.0 + 0j, 1j, np.exp(1j * np.deg2rad(122.0))])
    h = INTEGRATORS["rk4"].mode_limits(lam)
    # real-axis root of |R| = 1: 2.785293; imaginary axis: 2 sqrt 2; 2.6156 at 122 degrees
    assert h == pytest.approx([2.785293, 2.0 * np.sqrt(2.0), 2.6156], rel=2e-4)


@pytest.mark.parametrize("integrator", ["rk4", "zhai"])
@pytest.mark.parametrize("preset", ["flat-wagon", "bogie-ch5", "class-181"])
def test_step_bound_is_the_edge_of_the_damped_system(preset, integrator):
    """Independent check on the whole one-step matrix (vehicle damping is not classical, so
    Zhai's modal estimate alone would not be exact): stable just below, unstable above."""
    lin = assemble(System(vehicle_preset(preset), DiscreteMassTrack(), HertzContact(), 40.0))
    M, C, K, _, _ = lin.monolithic()
    b = step_bound(M, C, K, integrator)

    def radius(dt):
        return np.max(np.abs(np.linalg.eigvals(amplification_matrix(M, C, K, integrator, dt))))

    assert radius(0.999 * b) <= 1.0 + 1e-9
    # Zhai's verification lowers the modal estimate in 2 % steps, so the edge is within 2 %
    assert radius(1.021 * b) > 1.0 + 1e-9


def test_zhai_bound_on_the_quickstart_wagon_is_the_damped_one():
    """The flat wagon on discrete masses: omega_max dt <= 2.0 (undamped) accepted 4.74e-4 s;
    the damped system's edge is at omega_max dt = 1.36 (3.22e-4 s), and 4.0e-4 s (which gave
    sigma_P = 318 kN with nonlinear Hertz, tests/ensembles/test_runner.py) is refused."""
    lin = assemble(System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(),
                          40.0))
    w = max_frequency(lin)
    assert system_step_bound(lin, "zhai") * w == pytest.approx(1.36, abs=0.01)
    with pytest.raises(ModelError) as err:
        check_dt(4.0e-4, lin, "zhai")
    assert err.value.key == "run.dt"
    # RK4 keeps its radius rule where that is the smaller (lightly damped top mode)
    assert system_step_bound(lin, "rk4") == pytest.approx(2.785 / w, rel=1e-12)


def test_stiffened_hertz_springs_lower_the_bound():
    lin = assemble(System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(),
                          40.0))
    b1 = system_step_bound(lin, "zhai")
    b2 = system_step_bound(lin, "zhai", hertz_factor=2.0)
    # the top mode is the wheel on its Hertz spring: omega grows by up to sqrt 2
    assert b1 / np.sqrt(2.0) * 0.99 <= b2 < b1


@given(st.floats(min_value=1e-9, max_value=1.0, allow_nan=False))
def test_the_quoted_stability_bound_is_itself_accepted(bound):
    """The bound in the refusal is rounded down: the value quoted passes the check."""
    from taichi_rail.integrators import check_dt_against

    quoted = float(quoted_bound(bound))
    assert bound * (1.0 - 2e-3) < quoted <= bound
    assert check_dt_against(quoted, bound, "rk4") == quoted
