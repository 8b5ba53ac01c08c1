"""The peers of the benchmark (benchmarks/peers) agree with the numpy reference, and the
bench driver (benchmarks.bench_peers) reports what it measured and nothing it did not.

Fast: a few realisations and steps. numba and JAX are only in the ``bench`` extra (not
installed by CI): their tests skip cleanly without them.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from benchmarks.peers import PEERS, engine
from benchmarks.peers import problem as pb

R, STEPS = 8, 60


@pytest.fixture(scope="module")
def problem() -> pb.WagonProblem:
    return pb.make_problem(R, 2001, seed=3)


@pytest.fixture(scope="module")
def reference(problem: pb.WagonProblem) -> pb.PeerResult:
    return engine("numpy").run(problem, STEPS)


def _needs(module: str):
    return pytest.mark.skipif(importlib.util.find_spec(module) is None,
                              reason=f"{module} is not installed (bench extra)")


def test_problem_is_the_static_equilibrium(problem: pb.WagonProblem) -> None:
    # the start is at rest: the accelerations vanish to round-off of the static solve
    a = problem.model.acceleration(problem.y0, problem.v0, problem.force0)
    assert np.max(np.abs(a)) < 1e-6
    assert problem.eq.n == problem.model.n == 6


def test_peer_equations_are_the_models(problem: pb.WagonProblem) -> None:
    """The peers' own equations (from the assembled matrices) give the model's
    accelerations for a random state."""
    eq, m = problem.eq, problem.model
    rng = np.random.default_rng(0)
    y, v = rng.normal(size=(3, eq.n)) * 1e-3, rng.normal(size=(3, eq.n)) * 1e-2
    P = rng.uniform(1e5, 3e5, size=(3, eq.n_w))
    a = np.empty_like(y)
    nv = eq.n_v
    a[:, :nv] = eq.g_v - y[:, :nv] @ eq.A_K.T - v[:, :nv] @ eq.A_C.T - P @ eq.W.T
    a[:, nv:] = eq.track[:, 3] - eq.track[:, 0] * y[:, nv:] - eq.track[:, 1] * v[:, nv:]
    a[:, eq.rail_dofs] += eq.track[eq.rail_dofs - nv, 2] * P
    np.testing.assert_allclose(a, m.acceleration(y, v, P), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", ["numba", "jax"])
def test_compiled_peers_agree_with_reference(name: str, problem: pb.WagonProblem,
                                             reference: pb.PeerResult) -> None:
    if importlib.util.find_spec(name) is None:
        pytest.skip(f"{name} is not installed (bench extra)")
    res = engine(name).run(problem, STEPS)
    err = pb.compare(res, reference)  # raises beyond round-off
    assert max(err.values()) < pb.ROUND_OFF


def test_taichi_engine_agrees_with_reference(problem: pb.WagonProblem,
                                             reference: pb.PeerResult) -> None:
    mod = engine("taichi")
    mod.init(None)
    pb.compare(mod.run(problem, STEPS), reference)


def test_solve_ivp_agrees_to_stated_tolerance(problem: pb.WagonProblem) -> None:
    mod = engine("solve_ivp")
    sub = problem.subset(slice(0, 1))
    steps = 2000  # the sigma check needs a window past the start transient
    ref = engine("numpy").run(sub, steps)
    res, totals = mod.run(sub, steps)
    err = pb.compare(res, ref, tol=mod.STATE_TOL, sigma_tol=mod.SIGMA_TOL)
    assert err["sigma"] < mod.SIGMA_TOL and totals["nfev"] > steps


def test_compare_rejects_a_wrong_answer(problem: pb.WagonProblem,
                                        reference: pb.PeerResult) -> None:
    bad = pb.PeerResult(**{k: np.array(v, copy=True) for k, v in vars(reference).items()})
    bad.y[0, 0] *= 1.0 + 1e-6
    with pytest.raises(AssertionError, match="differs from the numpy reference"):
        pb.compare(bad, reference)


def test_problem_round_trip(tmp_path: Path, problem: pb.WagonProblem) -> None:
    problem.save(tmp_path / "p.npz")
    back = pb.WagonProblem.load(tmp_path / "p.npz")
    for name in ("y0", "v0", "force0"):
        np.testing.assert_array_equal(getattr(back, name), getattr(problem, name))
    np.testing.assert_array_equal(back.profiles.values, problem.profiles.values)
    assert back.dt == problem.dt


def test_pack_kernel_agrees_with_reference(problem: pb.WagonProblem,
                                           reference: pb.PeerResult) -> None:
    """The SIMD experiment's pack-of-4 kernel (realisation-fastest layout)."""
    from benchmarks.simd_experiment import PackEngine, from_packs, to_packs

    engine("taichi").init(None)
    a = np.arange(R * 3 * 2.0).reshape(R, 3, 2)
    np.testing.assert_array_equal(from_packs(to_packs(a, 4)), a)
    y0 = problem.y0.copy()
    pb.compare(PackEngine(problem, 4).run(STEPS), reference)
    np.testing.assert_array_equal(problem.y0, y0)  # the start is not overwritten


def test_bench_reports_measured_and_missing(monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import bench_peers as bench

    numba = engine("numba")
    monkeypatch.setattr(numba, "unavailable", lambda: "not installed")
    res = bench.run_bench(realisations=16, steps=20, peers=("numpy", "numba"),
                          check_steps=10, numpy_steps=10, verbose=False)
    out = capsys.readouterr().out
    assert res["engines"]["numba"] == {"status": "not installed",
                                       "ratio_ours_over_peer": None}
    for name in ("taichi", "numpy"):
        r = res["engines"][name]
        assert r["status"] == "ok", r
        assert r["realisation_steps_per_s"] > 0 and r["peak_memory_mib"] > 0
        assert r["check"]["err_y"] < pb.ROUND_OFF
    t = res["engines"]["taichi"]
    assert t["compile_cold_s"] > 0 and t["compile_warm_s"] > 0
    assert res["engines"]["numpy"]["memory_method"] == "tracemalloc"
    assert "not installed" in out and "taichi" in out
    assert set(PEERS) >= set(res["engines"]) - {"taichi"}


def test_bench_rejects_unknown_peer() -> None:
    from benchmarks import bench_peers as bench

    with pytest.raises(bench.BenchError, match="not known"):
        bench.run_bench(peers=("fortran",), verbose=False)
