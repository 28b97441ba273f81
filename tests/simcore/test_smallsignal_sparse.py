"""simcore.eigs_sparse: the sparse small-signal method against the dense one on public test
systems (IEEE 39, WECC 179, MATPOWER case300) with random VSM draws and with classical machines,
the exact removal of the structural zero mode, participation factors, batch consistency.

The sparse search itself (``simcore.eigs_sparse``: covering discs, no dense eig) is forced with
``DENSE_BELOW = 0``; by default reduced systems up to ``DENSE_BELOW`` coordinates take the dense
eig of the reduced ``A``. The 32-draw sweeps of every case are in ``bench/bench_eigs.py``; here
fewer draws of the larger cases keep the test time small."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.criteria import eigen_criteria
from simcore.eigs_sparse import VECTOR_MODES
from simcore.gsc_presets import get_gsc_preset
from simcore.powerflow import solve_power_flow
from simcore.smallsignal import analyse

DATA = Path(__file__).resolve().parents[1] / "data"
CASES = {"ieee39": "ieee39.raw", "wecc179": "wecc179.raw", "case300": "case300.m"}
DRAWS = {"ieee39": 32, "wecc179": 4, "case300": 1}
SAMPLED = ((0, 1, 1), (1, 1, 1), (1, 0, 0), (2, 0, 0))  # M22, D22, D11, K11 as (matrix, i, j)


def vsm_draws(case, B: int, seed: int) -> GSCSpec:
    """``B`` VSM realisations, ``M22, D22, D11, K11`` log-uniform over [0.01, 100] as the paper
    samples them (one value per realisation for every converter, as a campaign does)."""
    rng = np.random.default_rng(seed)
    mats = get_gsc_preset("vsm").matrices()
    n = len(case.generators)
    arr = [np.broadcast_to(mats[k], (B, n, 2, 2)).copy() for k in "MDK"]
    for m, i, j in SAMPLED:
        arr[m][:, :, i, j] = 10.0 ** rng.uniform(-2, 2, B)[:, None]
    return GSCSpec(M=arr[0], D=arr[1], K=arr[2])


def criteria_quantities(lam: np.ndarray) -> np.ndarray:
    """``max Re``, ``max(-Re)`` (fastest decay) and ``max |Im|`` (fastest oscillation)."""
    return np.array([lam.real.max(), (-lam.real).max(), np.abs(lam.imag).max()])


def assert_same_criteria(dense, sparse, t_min: float = 0.01) -> None:
    assert sparse.method == "sparse" and sparse.state_matrix is None
    np.testing.assert_array_equal(sparse.zero_mode_removed, dense.zero_mode_removed)
    np.testing.assert_array_equal(sparse.n_modes_total, dense.n_modes)
    for b in range(dense.eigenvalues.shape[0]):
        ref, got = criteria_quantities(dense.valid(b)), criteria_quantities(sparse.valid(b))
        np.testing.assert_allclose(got, ref, rtol=1e-8, atol=0, err_msg=f"realisation {b}")
    for a, b in zip(eigen_criteria(dense.eigenvalues, t_min),
                    eigen_criteria(sparse.eigenvalues, t_min), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module", params=sorted(CASES))
def public_case(request):
    case = load_case(DATA / CASES[request.param])
    return request.param, case, solve_power_flow(case)


@pytest.fixture
def search_forced(monkeypatch):
    """The sparse search on every reduced size it accepts (no dense eig of ``A`` by size)."""
    import simcore.eigs_sparse as es

    monkeypatch.setattr(es, "DENSE_BELOW", 0)


def test_sparse_criteria_equal_dense_on_random_vsm_draws(public_case, search_forced):
    name, case, pf = public_case
    B = DRAWS[name]
    system = build_system(case, vsm_draws(case, B, seed=11), B=B, pf=pf)
    dense, sparse = analyse(system, method="dense"), analyse(system, method="sparse")
    assert_same_criteria(dense, sparse)
    if name == "ieee39":  # the draws cover both verdicts of criterion 2
        assert np.any(dense.max_real > 0) and np.any(dense.max_real < 0)
    assert not np.any(sparse.fallback), sparse.fallback_reason
    if name != "ieee39":  # IEEE 39 reduces to fewer coordinates than the search accepts
        assert all(log is not None and log.shifts > 0 for log in sparse.search)


def test_sparse_criteria_equal_dense_with_classical_machines(search_forced):
    """WECC 179 with ANDES's GENCLS data (wecc_gencls.dyr), D = 2 on every machine."""
    case = load_case(DATA / "wecc179.raw", dyr=DATA / "wecc179_gencls.dyr")
    system = build_system(case, None, pf=solve_power_flow(case),
                          machines=MachineSpec("from-data", damping=2.0))
    dense, sparse = analyse(system, method="dense"), analyse(system, method="sparse")
    assert dense.zero_mode_removed[0]
    assert_same_criteria(dense, sparse)


# ------------------------------------------------------------------ zero mode, vectors, batch
@pytest.fixture(scope="module")
def ieee39():
    case = load_case(DATA / "ieee39.raw")
    return case, solve_power_flow(case)


def test_zero_mode_removed_exactly_without_angle_stiffness(ieee39):
    case, pf = ieee39
    mats = get_gsc_preset("vsm").matrices()
    system = build_system(case, GSCSpec(**mats), pf=pf)
    ss = analyse(system, method="sparse")
    dense = analyse(system, method="dense")
    assert ss.zero_mode_removed[0] and dense.zero_mode_removed[0]
    assert ss.n_modes_total[0] == dense.n_modes[0]
    lam = ss.valid(0)
    assert np.all(np.abs(lam) > 1e-6)  # no trace of the zero mode
    coi = -mats["D"][1, 1] / mats["M"][1, 1]  # the centre-of-inertia mode stays, exactly
    assert np.min(np.abs(dense.valid(0) - coi)) < 1e-9 * abs(coi)


def test_zero_mode_kept_with_angle_stiffness(ieee39, search_forced):
    case, pf = ieee39
    mats = get_gsc_preset("vsm").matrices()
    mats["K"][1, 1] = 0.1
    system = build_system(case, GSCSpec(**mats), pf=pf)
    ss, dense = analyse(system, method="sparse"), analyse(system, method="dense")
    assert not ss.zero_mode_removed[0]
    assert ss.n_modes_total[0] == dense.n_modes[0] == len(case.generators) * 3
    assert_same_criteria(dense, ss)


def test_tiny_centre_of_inertia_mode_is_kept_by_the_sparse_method():
    """``-D22/M22 = -1e-5`` next to the removed zero (WSCC 9: the dense eig of A, small)."""
    mats = get_gsc_preset("vsm").matrices()
    mats["D"][1, 1] = 1e-4
    ss = analyse(build_system(load_case("wscc9"), GSCSpec(**mats)), method="sparse")
    assert ss.zero_mode_removed[0] and ss.n_modes[0] == 8
    lam = ss.valid(0)
    assert lam[np.argmin(np.abs(lam))] == pytest.approx(-1e-5, rel=1e-6)


def test_participation_is_the_textbook_one_on_the_full_spectrum():
    """With the zero mode removed, the participation of each mode equals the one of the
    undeflated state matrix (its full eigendecomposition, left vectors = rows of R^-1)."""
    mats = get_gsc_preset("vsm").matrices()
    system = build_system(load_case("wscc9"), GSCSpec(**mats))
    ss = analyse(system, method="sparse")
    system.angle_stiff = lambda: np.ones(1, dtype=bool)  # dense: keep the zero mode
    full = analyse(system, method="dense")
    lam = ss.valid(0)
    idx = [int(np.argmin(np.abs(full.valid(0) - val))) for val in lam]
    np.testing.assert_allclose(ss.participation[0][:, : lam.size], full.participation[0][:, idx],
                               atol=1e-10)
    np.testing.assert_allclose(ss.participation[0][:, : lam.size].sum(axis=0), 1.0, atol=1e-12)


def test_participation_of_arpack_modes_equals_dense_with_angle_stiffness(search_forced):
    case = load_case(DATA / "wecc179.raw")
    mats = get_gsc_preset("vsm").matrices()
    mats["K"][1, 1] = 0.1
    system = build_system(case, GSCSpec(**mats), pf=solve_power_flow(case))
    ss, dense = analyse(system, method="sparse"), analyse(system, method="dense")
    assert not ss.fallback[0] and ss.search[0].shifts > 0
    lam = ss.valid(0)
    ref = dense.valid(0)
    idx = [int(np.argmin(np.abs(ref - val))) for val in lam]
    np.testing.assert_allclose(lam, ref[idx], rtol=1e-8)
    k = min(VECTOR_MODES, lam.size)  # the rightmost modes carry participation factors
    assert lam.size > k and np.all(np.diff(lam.real) <= 0)
    np.testing.assert_allclose(ss.participation[0][:, :k], dense.participation[0][:, idx[:k]],
                               atol=1e-8)
    assert np.all(np.isnan(ss.participation[0][:, k : lam.size]))


def test_batch_equals_one_realisation_at_a_time(ieee39):
    case, pf = ieee39
    B = 3
    spec = vsm_draws(case, B, seed=5)
    batch = analyse(build_system(case, spec, B=B, pf=pf), method="sparse")
    for b in range(B):
        one = analyse(build_system(case, GSCSpec(spec.M[b], spec.D[b], spec.K[b]), pf=pf),
                      method="sparse")
        assert one.n_modes[0] == batch.n_modes[b]
        # the batched Jacobian differs from the single one in the last bits only
        np.testing.assert_allclose(one.valid(0), batch.valid(b), rtol=1e-10)
        assert np.all(np.isnan(batch.eigenvalues[b, batch.n_modes[b]:]))


def test_auto_keeps_small_grids_dense_and_rejects_unknown_methods():
    system = build_system(load_case("wscc9"), GSCSpec(**get_gsc_preset("vsm").matrices()))
    ss = analyse(system)
    assert ss.method == "dense" and ss.state_matrix is not None
    np.testing.assert_array_equal(ss.n_modes_total, ss.n_modes)
    with pytest.raises(ValueError, match="method"):
        analyse(system, method="arnoldi")


# ------------------------------------------------------------------ consumers: run, summary, CLI
def _simulate_json(capsys, *args: str) -> dict:
    import json

    from service.cli import main

    assert main(["simulate", "--t-end", "1", "--dt", "0.02", "--no-event", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_modes_all_is_dense_and_criteria_follows_the_crossover(capsys, monkeypatch):
    import simcore.smallsignal as ss_mod

    dense = _simulate_json(capsys, "--modes", "all")
    assert dense["eigen_method"] == "dense" and dense["settings"]["modes"] == "all"
    assert dense["n_modes"] == dense["n_modes_total"] == 8
    auto = _simulate_json(capsys)  # wscc9 is far below the crossover: the same dense result
    assert auto["settings"]["modes"] == "criteria"
    assert auto["eigenvalues"] == dense["eigenvalues"]
    monkeypatch.setattr(ss_mod, "SPARSE_CROSSOVER", 0)  # every grid counts as large
    sparse = _simulate_json(capsys)
    assert sparse["eigen_method"] == "sparse" and sparse["n_modes_total"] == 8
    np.testing.assert_allclose(sparse["max_real_eig"], dense["max_real_eig"], rtol=1e-10)
    assert sparse["criteria"]["eig_stable"] == dense["criteria"]["eig_stable"]
    assert {m["dominant_states"] != "" for m in sparse["modes"]} == {True}
    from service.cli import main

    assert main(["simulate", "--t-end", "1", "--dt", "0.02", "--no-event"]) == 0
    assert "eigenvalues: 8 modes of 8 (sparse: rightmost and fastest)" in capsys.readouterr().out
    still_dense = _simulate_json(capsys, "--modes", "all")
    assert still_dense["eigen_method"] == "dense"


def test_cli_rejects_an_unknown_modes_choice(capsys):
    from service.cli import main

    assert main(["simulate", "--modes", "some"]) == 2
    assert "--modes" in capsys.readouterr().err


def test_run_table_with_the_sparse_method(ieee39):
    """``RunResult.table`` (max Re, fastest decay and oscillation) from the computed modes."""
    from simcore.integrate import IntegratorOptions
    from simcore.run import Scenario, simulate

    case, pf = ieee39
    spec = vsm_draws(case, 3, seed=3)
    common = dict(case=case, gsc=spec, B=3, screen_eigen=True,
                  integrator=IntegratorOptions(t_end=0.1, dt=0.02))
    import simcore.smallsignal as ss_mod

    dense = simulate(Scenario(**common, modes="all"), record=False, pf=pf).table()
    old = ss_mod.SPARSE_CROSSOVER
    ss_mod.SPARSE_CROSSOVER = 0
    try:
        res = simulate(Scenario(**common), record=False, pf=pf)
    finally:
        ss_mod.SPARSE_CROSSOVER = old
    assert res.small_signal.method == "sparse"
    sparse = res.table()
    for col in ("max_real_eig", "fastest_decay", "fastest_oscillation"):
        np.testing.assert_allclose(sparse[col], dense[col], rtol=1e-8)
    for col in ("eig_stable", "eig_fast_ok", "simulated"):
        np.testing.assert_array_equal(sparse[col], dense[col])


def test_vectors_by_inverse_iteration_equal_those_of_the_full_eig(monkeypatch):
    """Above ``DENSE_VECTORS`` the dense eig of ``A`` (small systems, fallback) keeps only the
    eigenvalues and the vectors come from inverse iteration: same participation factors."""
    import simcore.eigs_sparse as es

    mats = get_gsc_preset("vsm").matrices()
    system = build_system(load_case("wscc9"), GSCSpec(**mats))
    full = analyse(system, method="sparse")
    monkeypatch.setattr(es, "DENSE_VECTORS", 0)
    monkeypatch.setattr(es, "VECTOR_MODES", 5)
    inv = analyse(system, method="sparse")
    np.testing.assert_array_equal(inv.eigenvalues, full.eigenvalues)
    np.testing.assert_allclose(inv.participation[0][:, :5], full.participation[0][:, :5],
                               atol=1e-9)
    assert np.all(np.isnan(inv.participation[0][:, 5:8]))


def test_failed_search_falls_back_to_the_dense_eig_of_a_and_says_why(monkeypatch,
                                                                       search_forced):
    """With no disc allowed every realisation falls back: still the dense criteria, all
    modes, and the flag and the reason say so."""
    import simcore.eigs_sparse as es

    case = load_case(DATA / "wecc179.raw")
    system = build_system(case, vsm_draws(case, 2, seed=2), B=2, pf=solve_power_flow(case))
    dense = analyse(system, method="dense")
    monkeypatch.setattr(es, "MAX_SHIFTS", 0)
    sparse = analyse(system, method="sparse")
    assert np.all(sparse.fallback)
    assert all("covering not done after 0 discs" in r for r in sparse.fallback_reason)
    np.testing.assert_array_equal(sparse.n_modes, dense.n_modes)
    assert_same_criteria(dense, sparse)


def test_reduced_systems_below_the_crossover_take_the_dense_eig_of_a(ieee39):
    """Default: ``A`` of at most ``DENSE_BELOW`` coordinates is solved by a dense eig (every
    mode; not a fallback)."""
    case, pf = ieee39
    system = build_system(case, vsm_draws(case, 2, seed=4), B=2, pf=pf)
    dense, sparse = analyse(system, method="dense"), analyse(system, method="sparse")
    assert not np.any(sparse.fallback) and sparse.search == [None, None]
    np.testing.assert_array_equal(sparse.n_modes, dense.n_modes)
    assert_same_criteria(dense, sparse)


def test_scenario_without_participation_keeps_the_modes(ieee39, monkeypatch):
    """``Scenario(participation=False)`` (campaign chunks, the study) skips the sparse method's
    vectors: same modes and criteria, participation NaN; the default computes them."""
    import simcore.smallsignal as ss_mod
    from simcore.integrate import IntegratorOptions
    from simcore.run import Scenario, simulate

    case, pf = ieee39
    common = dict(case=case, gsc=vsm_draws(case, 2, seed=5), B=2, screen_eigen=True,
                  integrator=IntegratorOptions(t_end=0.1, dt=0.02))
    monkeypatch.setattr(ss_mod, "SPARSE_CROSSOVER", 0)
    with_p = simulate(Scenario(**common), record=False, pf=pf)
    without = simulate(Scenario(**common, participation=False), record=False, pf=pf)
    np.testing.assert_array_equal(with_p.small_signal.eigenvalues,
                                  without.small_signal.eigenvalues)
    assert np.isfinite(with_p.small_signal.participation[:, :, 0]).all()
    assert np.isnan(without.small_signal.participation).all()
