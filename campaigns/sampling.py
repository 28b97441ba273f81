"""Parameter draws of a campaign, reproducible per realisation.

Realisation ``i`` takes its values from ``(seed, i)`` alone: a generator
``np.random.default_rng([seed, i])`` gives one uniform number per draw column (spec order), then
one per random load-step sign. With ``sampling.method`` ``"sobol"`` or ``"lhs"`` the
``log_uniform``/``uniform`` columns come instead from a joint ``scipy.stats.qmc`` design over
those columns (point ``i`` of a scrambled Sobol' sequence, or row ``i`` of one Latin hypercube
of ``n_realisations`` points), seeded by ``seed``; ``values`` columns and signs still come from
the per-realisation generator. So any subset of indices, in any order and any chunking, gets
the same values as the whole run. (Sobol' and LHS designs depend on the SciPy version.)

``"saltelli"`` is the design of Sobol' sensitivity indices (Saltelli 2010, the one
``scipy.stats.sobol_indices`` evaluates): with ``d`` continuous columns and
``n = n_realisations / (d + 2)`` base points (a power of 2), the points of a scrambled Sobol'
sequence of dimension ``2 d`` (seeded by ``seed``) give the matrices ``A`` (first ``d``
coordinates) and ``B`` (last ``d``). Realisation ``i`` is row ``r = i % n`` of block
``b = i // n``: ``A`` (``b = 0``), ``B`` (``b = 1``) or ``AB_j`` (``b = 2 + j``: ``A`` with
column ``j`` taken from ``B``). Its ``values`` columns and signs come from the generator of
``(seed, r)``: the ``d + 2`` runs of one base row share them (common random numbers), so the
indices are those of the sampled parameters, the sign being a nuisance input averaged over.

``sampling.focus`` (random sampling only; campaigns.refine) makes the draw a defensive
mixture: the generator of ``(seed, i)`` gives one more uniform number, after all the others
(so the unbounded columns and the signs are those of the same spec without focus);
below ``focus.share`` the realisation is drawn inside ``focus.bounds`` (each bounded column's
uniform number mapped into the bounds' part of the unit interval), else as without focus.
:func:`focus_weights` gives the importance weights back to the parameters' own distribution.

``sampling.points`` (campaigns.tune) gives the values outright: realisation ``i`` takes
``points[col][i]`` for each listed column (the others, and the signs, are drawn as usual).
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pandas as pd
from scipy.stats import qmc

from campaigns.spec import CampaignSpec, ParameterSpec, resolve_base
from simcore.buslist import bus_choices
from simcore.gsc_presets import parse_parameter

__all__ = ["check_indices", "draw", "focus_weights", "parameter_arrays", "saltelli_blocks",
           "unit_design"]


def check_indices(spec: CampaignSpec, indices) -> np.ndarray:
    """``indices`` as a sorted int64 array; rejects repeats and values outside
    ``[0, n_realisations)``."""
    idx = np.asarray(indices)
    if idx.ndim != 1:
        raise ValueError(f"indices: expected a 1-D sequence, got shape {idx.shape}")
    if idx.size and not np.issubdtype(idx.dtype, np.integer) and np.any(np.mod(idx, 1) != 0):
        raise ValueError("indices: must be integers")
    idx = np.sort(idx.astype(np.int64))
    if idx.size and (idx[0] < 0 or idx[-1] >= spec.n_realisations):
        raise ValueError(
            f"indices: must lie in [0, n_realisations={spec.n_realisations}), "
            f"got {idx[0]}..{idx[-1]}"
        )
    if np.any(np.diff(idx) == 0):
        raise ValueError("indices: repeated realisation indices")
    return idx


def _engine(cls, d: int, seed: int):
    gen = np.random.default_rng(seed)
    try:
        return cls(d, scramble=True, rng=gen)
    except TypeError:  # SciPy < 1.15
        return cls(d, scramble=True, seed=gen)


@functools.lru_cache(maxsize=8)
def _lhs(d: int, seed: int, n: int) -> np.ndarray:
    pts = _engine(qmc.LatinHypercube, d, seed).random(n)
    pts.setflags(write=False)
    return pts


def _sobol(d: int, seed: int, idx: np.ndarray) -> np.ndarray:
    engine = _engine(qmc.Sobol, d, seed)
    lo, hi = int(idx[0]), int(idx[-1])
    if lo:
        engine.fast_forward(lo)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*balance properties.*")
        pts = engine.random(hi - lo + 1)
    return pts[idx - lo]


def saltelli_blocks(spec: CampaignSpec) -> tuple[int, int]:
    """``(n, d)`` of a ``saltelli`` design: base points and continuous columns."""
    d = sum(1 for p in spec.parameters for _ in p.columns if p.continuous)
    return spec.n_realisations // (d + 2), d


def _saltelli(d: int, seed: int, n: int, idx: np.ndarray) -> np.ndarray:
    """Rows ``idx`` of the stacked design ``[A; B; AB_1; ...; AB_d]``, ``(len(idx), d)``."""
    base = _sobol(2 * d, seed, np.arange(n))
    block, row = idx // n, idx % n
    out = base[row, :d].copy()  # A
    from_b = block == 1
    out[from_b] = base[row[from_b], d:]
    for j in range(d):
        sel = block == 2 + j
        out[sel, j] = base[row[sel], d + j]
    return out


def unit_design(spec: CampaignSpec, indices) -> np.ndarray:
    """``(n, k)`` uniform numbers in [0, 1) for the sorted ``indices``: one per draw column
    (spec order) then one per random load-step sign, before mapping to the ranges."""
    idx = check_indices(spec, indices)
    cols = [(p, c) for p in spec.parameters for c in p.columns]
    n_sign = sum(1 for ev in spec.load_steps if ev.sign == "random")
    k = len(cols) + n_sign
    focus = spec.sampling.focus
    u = np.empty((idx.size, k + (focus is not None)))
    method = spec.sampling.method
    n_base = saltelli_blocks(spec)[0] if method == "saltelli" else 0
    for row, i in enumerate(idx):
        key = int(i) % n_base if n_base else int(i)  # saltelli: shared by a base row
        u[row] = np.random.default_rng([spec.seed, key]).random(u.shape[1])
    if focus is not None:
        inside = u[:, k] < focus.share
        for j, (p, col) in enumerate(cols):
            if col in focus.bounds:
                a, b = _unit_bounds(p, *focus.bounds[col])
                u[inside, j] = a + u[inside, j] * (b - a)
        u = u[:, :k]
    cont = [j for j, (p, _) in enumerate(cols) if p.continuous]
    if cont and idx.size and method != "random":
        if method == "saltelli":
            u[:, cont] = _saltelli(len(cont), spec.seed, n_base, idx)
        elif method == "sobol":
            u[:, cont] = _sobol(len(cont), spec.seed, idx)
        else:
            u[:, cont] = _lhs(len(cont), spec.seed, spec.n_realisations)[idx]
    return u


def _unit_bounds(p: ParameterSpec, low: float, high: float) -> tuple[float, float]:
    """``[low, high]`` of parameter ``p`` as a part of the unit interval of its draw."""
    if p.distribution == "log_uniform":
        lo, hi = np.log(p.low), np.log(p.high)
        return (np.log(low) - lo) / (hi - lo), (np.log(high) - lo) / (hi - lo)
    return (low - p.low) / (p.high - p.low), (high - p.low) / (p.high - p.low)


def focus_weights(spec: CampaignSpec, draws: pd.DataFrame) -> np.ndarray:
    """Importance weights ``p(x) / q(x)`` of the rows of ``draws`` (columns of ``spec``): ``p``
    the parameters' own distribution, ``q`` the focus mixture ``(1 - s) p + s p_box``, so
    ``mean(w * f)`` estimates ``E_p[f]`` without bias; all 1 without focus. In
    ``[1 / (1 - s + s / vol), 1 / (1 - s)]``, ``vol`` the box's share of the unit cube."""
    focus = spec.sampling.focus
    if focus is None:
        return np.ones(len(draws))
    cont = {c: p for p in spec.parameters if p.continuous for c in p.columns}
    vol = 1.0
    inside = np.ones(len(draws), dtype=bool)
    for col, (lo, hi) in focus.bounds.items():
        a, b = _unit_bounds(cont[col], lo, hi)
        vol *= b - a
        v = draws[col].to_numpy(dtype=float)
        inside &= (v >= lo) & (v <= hi)
    s = focus.share
    return 1.0 / ((1 - s) + s * inside / vol)


def _map(p: ParameterSpec, u: np.ndarray) -> np.ndarray:
    if p.distribution == "log_uniform":
        lo, hi = np.log(p.low), np.log(p.high)
        return np.clip(np.exp(lo + u * (hi - lo)), p.low, p.high)
    if p.distribution == "uniform":
        return np.clip(p.low + u * (p.high - p.low), p.low, p.high)
    vals = np.asarray(p.values, dtype=float)
    return vals[np.minimum((u * vals.size).astype(int), vals.size - 1)]


def draw(spec: CampaignSpec, indices) -> pd.DataFrame:
    """The draws of realisations ``indices`` (sorted), one row each.

    Columns: ``index``; the sampled columns in spec order (``"M22"``, or ``"M22@bus3"`` for
    per-device parameters); tied followers (``"D21"``, copies of their leader); ``sign`` (and
    ``sign_2``, ... for further load steps): +-1.0, drawn when the step's sign is random, else
    the fixed sign; NaN when the contingency has no load step."""
    idx = check_indices(spec, indices)
    u = unit_design(spec, idx)
    out: dict[str, np.ndarray] = {"index": idx}
    j = 0
    for p in spec.parameters:
        for col in p.columns:
            out[col] = _map(p, u[:, j])
            j += 1
    for col, values in (spec.sampling.points or {}).items():  # explicit points (tuning)
        out[col] = np.asarray(values, dtype=float)[idx]
    for follower, leader in spec.follower_columns.items():
        out[follower] = out[leader].copy()
    steps = spec.load_steps
    if not steps:
        out["sign"] = np.full(idx.size, np.nan)
    for col, ev in zip(spec.sign_columns, steps, strict=False):
        if ev.sign == "random":
            out[col] = np.where(u[:, j] < 0.5, 1.0, -1.0)
            j += 1
        else:
            out[col] = np.full(idx.size, float(ev.sign))
    return pd.DataFrame(out)


def _targets(column: str, gsc_buses) -> tuple[str, np.ndarray]:
    """``"M22@bus3"`` -> ``("M22", mask of the converters at bus 3)``."""
    name, _, bus = column.partition("@bus")
    buses = np.asarray(gsc_buses)
    if not bus:
        return name, np.ones(buses.size, dtype=bool)
    mask = buses == int(bus)
    if not mask.any():
        raise ValueError(f"{column}: no converter at bus {bus} "
                         f"({bus_choices(buses.tolist(), int(bus), 'converter buses')})")
    return name, mask


def parameter_arrays(spec: CampaignSpec, draws: pd.DataFrame, n_gsc: int, gsc_buses, base=None):
    """``(M, D, K, dual)`` for the rows of ``draws``: ``M, D, K`` float ``(B, n_gsc, 2, 2)``,
    ``dual`` bool ``(B, n_gsc)``.

    Starts from ``base`` (``(M, D, K, dual)`` broadcastable to ``(n_gsc, 2, 2)`` / ``(n_gsc,)``;
    default :func:`campaigns.spec.resolve_base`), sets every sampled column on its devices
    (plain columns on all converters), then the tied followers from their leaders."""
    if len(gsc_buses) != n_gsc:
        raise ValueError(f"gsc_buses: {len(gsc_buses)} buses for n_gsc = {n_gsc}")
    M0, D0, K0, dual0 = resolve_base(spec) if base is None else base
    B = len(draws)
    mats = {
        m: np.broadcast_to(np.asarray(v, float), (B, n_gsc, 2, 2)).copy()
        for m, v in zip("MDK", (M0, D0, K0), strict=True)
    }
    dual = np.broadcast_to(np.asarray(dual0, bool), (B, n_gsc)).copy()
    followers = spec.follower_columns
    order = [*spec.draw_columns, *followers]
    for col in order:
        source = followers.get(col, col)
        if source not in draws:
            raise ValueError(f"draws: missing column {source!r}")
        name, mask = _targets(col, gsc_buses)
        m, i, j = parse_parameter(name)
        values = draws[source].to_numpy(dtype=float)
        mats[m][:, mask, i, j] = values[:, None]
    return mats["M"], mats["D"], mats["K"], dual
