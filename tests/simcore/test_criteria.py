"""simcore.criteria: each criterion, the verdicts and the failure reasons, on hand-made inputs."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.criteria import CriteriaOptions, SettlingWindow, eigen_criteria, judge

OPT = CriteriaOptions()  # eps 1e-10 (1 + j), T_min 0.01 s, band 0.1 pu, v in [0.5, 1.5]
N_GSC, N_BUS = 2, 3
GOOD_EIG = np.array([-1.0 + 2.0j, -1.0 - 2.0j, -50.0, np.nan])  # NaN: padding


def verdict(
    B=1,
    rho_dev=0.0,
    omega_dev=0.0,
    in_service=True,
    eig=GOOD_EIG,
    failed=False,
    reason="",
    omega_final=1.0,
    v_final=1.0,
    opt=OPT,
):
    """``judge`` on one converter set-up, every input broadcast to its shape."""

    def full(val, shape, dtype=float):
        return np.broadcast_to(np.asarray(val, dtype=dtype), shape).copy()

    return judge(
        opt,
        full(rho_dev, (B, N_GSC)),
        full(omega_dev, (B, N_GSC)),
        full(in_service, (B, N_GSC), bool),
        full(eig, (B, np.shape(eig)[-1]), complex),
        full(failed, (B,), bool),
        full(reason, (B,), object),
        full(omega_final, (B, N_GSC)),
        full(v_final, (B, N_BUS)),
    )


def test_everything_fine_is_stable():
    v = verdict()
    for name in (
        "cf_settled",
        "eig_stable",
        "eig_fast_ok",
        "sim_ok",
        "limits_ok",
        "paper_stable",
        "stable",
    ):
        assert getattr(v, name)[0], name
    assert v.failure_reason[0] == ""
    assert v.row(0) == {
        "criteria": {
            "cf_settled": True,
            "eig_stable": True,
            "eig_fast_ok": True,
            "sim_ok": True,
            "limits_ok": True,
        },
        "stable": True,
        "paper_stable": True,
        "failure_reason": "",
    }


@pytest.mark.parametrize(
    "lam, stable, fast",
    [
        (-1.0 + 2.0j, True, True),
        (1e-9 + 1.0j, False, True),  # positive real part
        (0.0, False, True),  # max Re < 0 is strict
        (-100.0, True, False),  # -Re = 1 / T_min
        (-99.9, True, True),
        (-1.0 + 2j * np.pi / 0.01, True, False),  # |Im| = 2 pi / T_min
        (-1.0 - 628.0j, True, True),  # just below 628.32
        (-200.0 + 700.0j, True, False),
    ],
)
def test_eigen_criteria(lam, stable, fast):
    eig = np.array([[lam, -2.0, np.nan]])
    s, f = eigen_criteria(eig, 0.01)
    assert (bool(s[0]), bool(f[0])) == (stable, fast)


def test_eigen_criteria_ignore_padding_and_respect_t_min():
    eig = np.array([[np.nan, np.nan], [-1.0, np.nan], [-30.0, np.nan]])
    s, f = eigen_criteria(eig, 0.01)
    assert list(s) == [True, True, True] and list(f) == [True, True, True]
    s, f = eigen_criteria(eig, 0.05)  # 1 / T_min = 20
    assert list(f) == [True, True, False]


@pytest.mark.parametrize("which", ["rho", "omega"])
def test_settling_tolerance(which):
    dev = np.array([[2e-10, 0.0], [5e-11, 5e-11], [1e-10, 0.0]])
    kw = {f"{which}_dev": dev}
    v = verdict(B=3, **kw)
    assert list(v.cf_settled) == [False, True, True]
    assert list(v.paper_stable) == [False, True, True]
    assert v.failure_reason[0] == "cf_not_settled"


def test_tripped_converters_leave_the_settling_and_frequency_criteria():
    v = verdict(omega_dev=[[1.0, 0.0]], omega_final=[[1.5, 1.0]], in_service=[[False, True]])
    assert v.cf_settled[0] and v.limits_ok[0] and v.stable[0]


def test_limits_are_separate_from_the_paper_verdict():
    v = verdict(
        B=4,
        omega_final=np.array([[1.2, 1.0], [1.0, 1.0], [1.0, 0.95], [1.0, 1.0]]),
        v_final=np.array([[1.0] * 3, [1.0, 0.4, 1.0], [1.0] * 3, [1.0, 1.6, 1.0]]),
    )
    assert list(v.limits_ok) == [False, False, True, False]
    assert list(v.paper_stable) == [True, True, True, True]
    assert list(v.stable) == [False, False, True, False]
    assert list(v.failure_reason) == ["limits", "limits", "", "limits"]
    off = verdict(omega_final=1.2, opt=CriteriaOptions(check_limits=False))
    assert not off.limits_ok[0] and off.stable[0] and off.failure_reason[0] == ""


def test_failure_reasons():
    v = verdict(
        B=5,
        eig=np.array(
            [
                GOOD_EIG,
                [0.5, -1.0, np.nan, np.nan],
                [-150.0, -1, np.nan, np.nan],
                [0.5, -150.0, np.nan, np.nan],
                GOOD_EIG,
            ]
        ),
        omega_dev=np.array([[0.0, 0.0], [1e-3, 0.0], [0.0, 0.0], [1e-3, 0.0], [0.0, 0.0]]),
        failed=[False, False, False, False, True],
        reason=["", "", "", "", "newton_divergence"],
    )
    assert list(v.failure_reason) == [
        "",
        "eig_unstable",
        "eig_fast",
        "eig_unstable",
        "newton_divergence",
    ]
    assert not v.sim_ok[4] and not v.cf_settled[4] and not v.limits_ok[4]
    assert not v.paper_stable[4] and not v.stable[4]
    assert v.eig_stable[4]  # the eigen criteria are still reported


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"eps": 0.0 + 1e-10j}, "eps"),
        ({"eps": 1e-10 - 1e-10j}, "eps"),
        ({"window_s": 0.0}, "window_s"),
        ({"t_min": -0.01}, "t_min"),
        ({"freq_band": 0.0}, "freq_band"),
        ({"v_range": (1.5, 0.5)}, "v_range"),
        ({"v_range": (-0.1, 1.5)}, "v_range"),
    ],
)
def test_options_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CriteriaOptions(**kwargs)


def test_settling_window_keeps_only_the_last_window():
    w = SettlingWindow(np.array([0]), np.array([1]), t_start=1.0)

    def z(rho, om):
        return np.array([[rho, om]])

    w.start(0.0, z(5.0, 9.0), np.zeros(1))
    w.step(0.0, 0.5, z(5.0, 9.0), z(5.0, 9.0), np.zeros(1), np.ones(1, bool))
    w.step(0.5, 1.0, z(5.0, 9.0), z(0.3, 1.1), np.zeros(1), np.ones(1, bool))
    w.step(1.0, 1.5, z(0.3, 1.1), z(0.1, 1.0), np.zeros(1), np.ones(1, bool))
    rho_dev, omega_dev = w.deviations()
    np.testing.assert_allclose(rho_dev, [[0.2]])
    np.testing.assert_allclose(omega_dev, [[0.1]])


def test_settling_window_never_reached_is_not_settled():
    w = SettlingWindow(np.array([0, 2]), np.array([1, 3]), t_start=1.0)
    w.start(0.0, np.zeros((2, 4)), np.zeros(2))
    w.step(0.0, 0.5, np.zeros((2, 4)), np.zeros((2, 4)), np.zeros(2), np.ones(2, bool))
    rho_dev, omega_dev = w.deviations()
    assert rho_dev.shape == omega_dev.shape == (2, 2)
    assert np.all(np.isinf(rho_dev)) and np.all(np.isinf(omega_dev))
