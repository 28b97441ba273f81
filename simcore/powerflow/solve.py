"""Newton-Raphson power flow in polar coordinates with generator voltage control.

Unknowns: the angle of every non-slack bus and the magnitude of every bus whose voltage no
generator holds. Equations: P balance at every non-slack bus, Q balance at every bus without
a regulating plant, and the reactive sharing between plants that regulate one bus
(:mod:`simcore.powerflow.controls`). Reactive limits are enforced by an outer loop folded into
the iteration: once the mismatch is small, units beyond a limit are held at it and held units
are released where they would come back inside their range; the iteration then goes on with
the new equations until the mismatch converges with no unit to switch.
"""

from __future__ import annotations

import numpy as np

from simcore.case import Case
from simcore.network import Network, build_network
from simcore.powerflow.controls import Structure, Units, structure, switch_limits, unit_q
from simcore.powerflow.jacobian import Assembler, SingularJacobianError
from simcore.powerflow.merge import merge_zero_impedance
from simcore.powerflow.options import PowerFlowOptions
from simcore.powerflow.result import PowerFlowError, PowerFlowResult


def solve_power_flow(case: Case, options: PowerFlowOptions | None = None, *,
                     network: Network | None = None) -> PowerFlowResult:
    """Solve ``case``; raises :class:`PowerFlowError` naming the worst mismatch if it fails.

    ``network`` (the case's admittance matrix, e.g. with branch outages) is only for cases
    without zero-impedance branches, whose buses the power flow merges first."""
    options = options or PowerFlowOptions()
    merged = merge_zero_impedance(case)
    if merged is None:
        return _solve(case, case, options, network or build_network(case), None)
    if network is not None:
        raise ValueError("solve_power_flow: network= cannot be used with a case that has "
                         "zero-impedance branches (their buses are merged)")
    return _solve(case, merged.case, options, build_network(merged.case), merged.position)


def _bus_arrays(case: Case) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per bus: constant-power load (drawn), and the constant-current and constant-impedance
    load at 1 pu: the demand is ``load + cur v + imp v^2``."""
    n = case.n_bus
    pos, data = case.arrays.load_pos, case.arrays.load
    load, cur, imp = (np.zeros(n, dtype=complex) for _ in range(3))
    for k, arr in enumerate((load, cur, imp)):
        np.add.at(arr, pos, data[:, 2 * k] + 1j * data[:, 2 * k + 1])
    return load, cur, imp


class _Problem:
    """The solved case's fixed data: network, loads, units, bus kinds."""

    def __init__(self, case: Case, net: Network):
        self.case, self.net = case, net
        self.kinds = case.arrays.bus_kind
        self.units = Units.of(case)
        self.load, self.cur, self.imp = _bus_arrays(case)
        self.voltage_dependent = bool(np.any(self.cur) or np.any(self.imp))
        p_gen = np.zeros(case.n_bus)
        np.add.at(p_gen, self.units.bus, self.units.p)
        self.p_gen = p_gen
        self.y = net.sparse()
        self.abs_y = net.sparse(np.abs(net.values))
        self.diag = net.diagonal_positions

    def injections(self, v: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``S = V conj(Y V)`` (as :func:`simcore.network.injections`, Y kept)."""
        V = v * np.exp(1j * theta)
        return V * np.conj(self.y @ V)

    def jacobian(self, v: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dS/dtheta, dS/dv`` over the pattern (as :func:`simcore.network.injection_jacobian`),
        with the voltage-dependent loads' ``dS/dv`` on the diagonal."""
        net = self.net
        V = v * np.exp(1j * theta)
        term = V[net.rows] * np.conj(net.values * V[net.cols])
        S = V * np.conj(self.y @ V)
        d_theta = -1j * term
        d_v = term / v[net.cols]
        d_theta[self.diag] += 1j * S
        d_v[self.diag] += S / v
        if self.voltage_dependent:
            d_v[self.diag] += self.cur + 2.0 * self.imp * v
        return d_theta, d_v

    def spec(self, st: Structure, v: np.ndarray) -> np.ndarray:
        """Specified injection per bus (generation less demand), free plant Q excluded."""
        s = (self.p_gen + 1j * st.q_fixed) - self.load
        if self.voltage_dependent:
            s = s - self.cur * v - self.imp * v**2
        return s

    def scale(self, v: np.ndarray) -> float:
        """Flow scale ``max_i v_i sum_j |Y_ij| v_j`` (pu), the size of round-off."""
        return float(np.max(v * (self.abs_y @ v))) if v.size else 0.0


def _equations(st: Structure, ds: np.ndarray) -> np.ndarray:
    share = ds.imag[st.share_bus] - st.share_ratio * ds.imag[st.share_ref]
    return np.concatenate([ds.real[st.p_rows], ds.imag[st.q_rows], share])


def _solve(case: Case, solved: Case, options: PowerFlowOptions, net: Network,
           position: np.ndarray | None) -> PowerFlowResult:
    prob = _Problem(solved, net)
    units = prob.units
    switcher = _Switcher(units, options) if options.q_limits else None
    limit = _initial_limits(units) if options.q_limits else np.zeros(units.n, dtype=np.int8)
    st = structure(prob.kinds, units, limit)
    asm: Assembler | None = None
    v = solved.arrays.bus_vm.copy()
    theta = np.deg2rad(solved.arrays.bus_va_deg)
    v[st.held] = units.v_set[st.held]
    best, stalled, mismatch, f = np.inf, 0, np.inf, np.zeros(0)
    steps = 0  # Newton steps (factorisations) taken
    while True:
        ds = prob.injections(v, theta) - prob.spec(st, v)
        f = _equations(st, ds)
        mismatch = float(np.max(np.abs(f))) if f.size else 0.0
        if not np.isfinite(mismatch):
            break
        converged = mismatch < options.tol or mismatch < options.rel_tol * prob.scale(v)
        if mismatch < 0.5 * best:
            best, stalled = mismatch, 0
        else:
            stalled += 1
        if not converged and stalled >= options.stall_iters:
            if mismatch >= options.stall_tol:
                raise PowerFlowError(
                    f"power flow of {case.name!r} stagnated at iteration {steps}: no "
                    f"progress in {stalled} iterations, max mismatch {mismatch:.3e} pu "
                    f"({_worst(solved, st, f)})")
            converged = True  # at the round-off floor
        if switcher is not None and (converged or mismatch < options.q_check_tol):
            new = switcher.next(st, limit, ds.imag, v)
            if new is not None:  # other equations: evaluate them at the same point
                limit, st, asm = new, structure(prob.kinds, units, new), None
                v[st.held] = units.v_set[st.held]
                best, stalled = np.inf, 0
                continue
        if converged:
            return _finish(case, prob, st, limit, v, theta, steps, mismatch, position)
        if steps == options.max_iter:
            break
        d_theta, d_v = prob.jacobian(v, theta)
        try:
            if asm is None:
                asm = Assembler(net, st)
            dx = asm.solve(asm.matrix(d_theta, d_v), -f)
        except SingularJacobianError:
            raise PowerFlowError(
                f"power flow of {case.name!r}: singular Jacobian at iteration {steps} "
                f"(an island or a bus without a path to the slack?); worst mismatch: "
                f"{_worst(solved, st, f)} ({mismatch:.3e} pu)") from None
        n_th = st.theta_cols.size
        theta[st.theta_cols] += dx[:n_th]
        v[st.v_cols] += dx[n_th:]
        steps += 1
    worst = _worst(solved, st, f) if np.isfinite(mismatch) else "NaN"
    raise PowerFlowError(
        f"power flow of {case.name!r} did not converge in {options.max_iter} iterations: "
        f"max mismatch {mismatch:.3e} pu ({worst})")


class _Switcher:
    """The reactive-limit outer loop: at most ``max_switch_rounds`` changes of the limit
    state; once a state comes back (a cycle), units are only held, never released."""

    def __init__(self, units: Units, options: PowerFlowOptions):
        self.units, self.rounds_left = units, options.max_switch_rounds
        self.release = True
        self.seen: set[bytes] = set()

    def next(self, st: Structure, limit: np.ndarray, free_q: np.ndarray,
             v: np.ndarray) -> np.ndarray | None:
        """The new limit state, or None where nothing changes."""
        if self.rounds_left <= 0:
            return None
        self.seen.add(limit.tobytes())
        new = switch_limits(self.units, st, limit, free_q, v, self.release)
        if np.array_equal(new, limit):
            return None
        if new.tobytes() in self.seen:
            self.release = False
            new = switch_limits(self.units, st, limit, free_q, v, release=False)
            if np.array_equal(new, limit):
                return None
        self.rounds_left -= 1
        return new


def _initial_limits(units: Units) -> np.ndarray:
    """Units whose stored output ``q`` sits at a limit start held there (a solved case's
    state; the iteration releases those that should not be)."""
    limit = np.zeros(units.n, dtype=np.int8)
    can = (units.reg >= 0) & ~units.at_slack
    limit[can & (units.q >= units.q_max)] = 1
    limit[can & (units.q <= units.q_min) & (units.q < units.q_max)] = -1
    return limit


def _worst(case: Case, st: Structure, f: np.ndarray) -> str:
    """The equation with the largest mismatch, in words."""
    if not f.size:
        return "no equations"
    k = int(np.argmax(np.abs(f)))
    n_p, n_q = st.p_rows.size, st.q_rows.size
    if k < n_p:
        return f"P balance at bus {case.buses[st.p_rows[k]].number}"
    if k < n_p + n_q:
        return f"Q balance at bus {case.buses[st.q_rows[k - n_p]].number}"
    s = k - n_p - n_q
    return (f"reactive sharing of bus {case.buses[st.share_bus[s]].number} with bus "
            f"{case.buses[st.share_ref[s]].number}")


def _finish(case: Case, prob: _Problem, st: Structure, limit: np.ndarray, v: np.ndarray,
            theta: np.ndarray, iterations: int, mismatch: float,
            position: np.ndarray | None) -> PowerFlowResult:
    """Per-unit outputs (P as scheduled, the slack's by ``mbase``; Q by ``rmpct`` within each
    plant, or as fixed), mapped back to the buses of ``case``."""
    units = prob.units
    s_calc = prob.injections(v, theta)
    demand = prob.load + prob.cur * v + prob.imp * v**2
    s_gen_bus = s_calc + demand
    free_q = s_gen_bus.imag - st.q_fixed
    gen_q = unit_q(units, st, free_q, limit)
    gen_p = units.p.copy()
    at = units.at_slack
    if np.any(at):
        mb_bus = np.zeros(v.size)
        np.add.at(mb_bus, units.bus, units.mbase)
        gen_p[at] = s_gen_bus.real[units.bus[at]] * (units.mbase[at] / mb_bus[units.bus[at]])
    if position is not None:
        v, theta = v[position], theta[position]
    return PowerFlowResult(case, v.copy(), theta.copy(), gen_p, gen_q, iterations, mismatch,
                           q_limit=limit.copy())
