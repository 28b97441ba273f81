"""Newton-Raphson power flow in polar coordinates (slack, PV, PQ), sparse."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from simcore.case import Case
from simcore.network import Network, build_network, injection_jacobian, injections


class PowerFlowError(RuntimeError):
    """The power flow did not converge; the message names the worst bus and equation."""


@dataclass(frozen=True)
class PowerFlowResult:
    """Solved operating point; arrays in bus order of ``case.buses``, pu system base, radians."""

    case: Case
    v: np.ndarray  # (n_bus,)
    theta: np.ndarray  # (n_bus,) rad
    gen_p: np.ndarray  # (n_gen,) pu system base
    gen_q: np.ndarray  # (n_gen,)
    iterations: int
    max_mismatch: float

    def bus_frame(self) -> pd.DataFrame:
        return pd.DataFrame(
            {"bus": self.case.bus_numbers, "v": self.v, "theta_deg": np.rad2deg(self.theta)}
        )

    def generator_frame(self) -> pd.DataFrame:
        return pd.DataFrame(
            {"bus": [g.bus for g in self.case.generators], "p": self.gen_p, "q": self.gen_q}
        )


def _specified_injections(case: Case) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per bus: constant injection (generation less constant-power load), and the
    constant-current and constant-impedance load at 1 pu (drawn: ``s = s0 - cur v - imp v^2``)."""
    s = np.zeros(case.n_bus, dtype=complex)
    cur = np.zeros(case.n_bus, dtype=complex)
    imp = np.zeros(case.n_bus, dtype=complex)
    for gen in case.generators:
        s[case.bus_index(gen.bus)] += complex(gen.p, gen.q)
    for load in case.loads:
        i = case.bus_index(load.bus)
        s[i] -= complex(load.p, load.q)
        cur[i] += complex(load.p_i, load.q_i)
        imp[i] += complex(load.p_z, load.q_z)
    return s, cur, imp


def solve_power_flow(
    case: Case, tol: float = 1e-12, max_iter: int = 30, network: Network | None = None
) -> PowerFlowResult:
    """Solve ``case``; raises :class:`PowerFlowError` naming the worst mismatch if it fails."""
    net = network or build_network(case)
    n = case.n_bus
    kinds = np.array([b.kind for b in case.buses])
    pv_or_slack = kinds != "pq"
    v = np.array([b.vm for b in case.buses], dtype=float)
    theta = np.deg2rad([b.va_deg for b in case.buses])
    for gen in case.generators:
        i = case.bus_index(gen.bus)
        if pv_or_slack[i]:
            v[i] = gen.v_set
    s_const, s_cur, s_imp = _specified_injections(case)
    voltage_dependent = bool(np.any(s_cur) or np.any(s_imp))
    s_spec = s_const
    p_rows = np.nonzero(kinds != "slack")[0]
    q_rows = np.nonzero(kinds == "pq")[0]
    theta_cols, v_cols = p_rows, q_rows
    mismatch = np.inf
    for iteration in range(max_iter + 1):
        s_calc = injections(net, v, theta)
        if voltage_dependent:
            s_spec = s_const - s_cur * v - s_imp * v**2
        ds = s_calc - s_spec
        f = np.concatenate([ds.real[p_rows], ds.imag[q_rows]])
        mismatch = float(np.max(np.abs(f))) if f.size else 0.0
        if not np.isfinite(mismatch):
            break
        if mismatch < tol:
            return _result(case, net, v, theta, iteration, mismatch)
        if iteration == max_iter:
            break
        d_theta, d_v, _ = injection_jacobian(net, v, theta)
        jt = sp.csr_matrix((d_theta, (net.rows, net.cols)), shape=(n, n))
        jv = sp.csr_matrix((d_v, (net.rows, net.cols)), shape=(n, n))
        if voltage_dependent:
            jv = jv + sp.diags(s_cur + 2.0 * s_imp * v, format="csr")
        jac = sp.bmat(
            [
                [jt.real[p_rows][:, theta_cols], jv.real[p_rows][:, v_cols]],
                [jt.imag[q_rows][:, theta_cols], jv.imag[q_rows][:, v_cols]],
            ],
            format="csc",
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", spla.MatrixRankWarning)
            dx = spla.spsolve(jac, -f)
        if not np.all(np.isfinite(dx)):
            raise PowerFlowError(
                f"power flow of {case.name!r}: singular Jacobian at iteration {iteration} "
                f"(an island or a bus without a path to the slack?); worst mismatch: "
                f"{_worst_equation(case, p_rows, q_rows, f)} ({mismatch:.3e} pu)"
            )
        theta[theta_cols] += dx[: theta_cols.size]
        v[v_cols] += dx[theta_cols.size :]
    worst = _worst_equation(case, p_rows, q_rows, f) if np.isfinite(mismatch) else "NaN"
    raise PowerFlowError(
        f"power flow of {case.name!r} did not converge in {max_iter} iterations: "
        f"max mismatch {mismatch:.3e} pu ({worst})"
    )


def _worst_equation(case: Case, p_rows: np.ndarray, q_rows: np.ndarray, f: np.ndarray) -> str:
    k = int(np.argmax(np.abs(f)))
    rows = np.concatenate([p_rows, q_rows])
    eq = "P" if k < p_rows.size else "Q"
    return f"{eq} balance at bus {case.buses[rows[k]].number}"


def _result(case: Case, net: Network, v, theta, iterations: int, mismatch: float):
    s_calc = injections(net, v, theta)
    load = np.zeros(case.n_bus, dtype=complex)
    for ld in case.loads:
        i = case.bus_index(ld.bus)
        load[i] += ld.demand(v[i])
    s_gen_bus = s_calc + load
    gen_p = np.zeros(len(case.generators))
    gen_q = np.zeros(len(case.generators))
    # share each bus's generation: P as scheduled (slack takes the rest), Q by rating
    for i in range(case.n_bus):
        idx = [k for k, g in enumerate(case.generators) if case.bus_index(g.bus) == i]
        if not idx:
            continue
        mb = np.array([case.generators[k].mbase for k in idx])
        share = mb / mb.sum()
        sched = np.array([case.generators[k].p for k in idx])
        if case.buses[i].kind == "slack":
            gen_p[idx] = s_gen_bus[i].real * share
        else:
            gen_p[idx] = sched
        gen_q[idx] = s_gen_bus[i].imag * share
    return PowerFlowResult(case, v.copy(), theta.copy(), gen_p, gen_q, iterations, mismatch)
