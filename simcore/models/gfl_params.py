"""Parameters of the grid-following converter (REGC_A + REEC_A, optional PLL), pu of the
unit's rating (MBASE), times in s. Defaults and their sources: docs/models.md."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields

Q_CONTROLS = ("q", "pf", "v")  # constant Q, constant power factor, local voltage PI
PRIORITIES = ("q", "p")  # current limit priority (REEC_A PQFLAG 0 / 1)
LAG_TIMES = ("trv", "tp", "tiq", "tpord", "tfltr")  # may be 0 (algebraic)


@dataclass(frozen=True)
class GFLParams:
    """One parameter set for every converter of a system; ``ValueError`` names the field."""

    q_control: str = "q"
    pq_priority: str = "q"
    pll: bool = False
    kp_pll: float = 42.4  # rad/s per pu voltage (zeta = 0.707 with ki_pll at v = 1)
    ki_pll: float = 900.0  # rad/s^2 per pu voltage (omega_n = 30 rad/s at v = 1)
    # REGC_A
    tg: float = 0.02
    rrpwr: float = 10.0
    brkpt: float = 0.9
    zerox: float = 0.4
    lvpl1: float = 1.22
    lvplsw: bool = True
    volim: float = 1.2
    lvpnt1: float = 0.8
    lvpnt0: float = 0.4
    iolim: float = -1.3
    tfltr: float = 0.02
    khv: float = 0.7
    iqrmax: float = 99.0
    iqrmin: float = -99.0
    # REEC_A
    v_dip: float = 0.9
    v_up: float = 1.1
    trv: float = 0.02
    dbd1: float = -0.05
    dbd2: float = 0.05
    kqv: float = 2.0
    iqh1: float = 1.05
    iql1: float = -1.05
    v_ref0: float = 0.0  # 0: the power-flow voltage
    tp: float = 0.05
    q_max: float = 0.436
    q_min: float = -0.436
    kvp: float = 0.0
    kvi: float = 40.0
    kc: float = 0.0  # pu voltage / pu Q: reactive droop of the voltage control (REPC_A's Kc)
    tiq: float = 0.02
    p_max: float = 1.0
    p_min: float = 0.0
    i_max: float = 1.3
    tpord: float = 0.02
    vdl: bool = False  # VDL1/VDL2 voltage-dependent current limits (else i_max alone)
    vq_points: tuple[float, ...] = (0.2, 0.4, 0.8, 1.0)
    iq_points: tuple[float, ...] = (2.0, 4.0, 8.0, 10.0)
    vp_points: tuple[float, ...] = (0.2, 0.4, 0.8, 1.0)
    ip_points: tuple[float, ...] = (2.0, 4.0, 8.0, 12.0)

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"{name}: {why}, got {getattr(self, name)!r}")

        if self.q_control not in Q_CONTROLS:
            raise bad("q_control", f"must be one of {list(Q_CONTROLS)}")
        if self.pq_priority not in PRIORITIES:
            raise bad("pq_priority", f"must be one of {list(PRIORITIES)}")
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, (bool, str, tuple)):
                continue
            if not isinstance(val, (int, float)) or not math.isfinite(val):
                raise bad(f.name, "must be a finite number")
        for name in ("pll", "lvplsw", "vdl"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "must be true or false")
        positive = ("tg", "kp_pll", "ki_pll", "rrpwr", "i_max", "iqrmax")
        for name in positive:
            if not getattr(self, name) > 0:
                raise bad(name, "must be > 0")
        for name in LAG_TIMES:
            if getattr(self, name) < 0:
                raise bad(name, "must be >= 0")
        for name in ("khv", "kqv", "kvp", "kvi", "kc", "v_ref0"):
            if getattr(self, name) < 0:
                raise bad(name, "must be >= 0")
        pairs = (("zerox", "brkpt"), ("lvpnt0", "lvpnt1"), ("v_dip", "v_up"),
                 ("dbd1", "dbd2"), ("iql1", "iqh1"), ("q_min", "q_max"), ("p_min", "p_max"),
                 ("iqrmin", "iqrmax"))
        for lo, hi in pairs:
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo}: must be below {hi} ({getattr(self, lo)!r} >= "
                                 f"{getattr(self, hi)!r})")
        if self.dbd1 > 0 or self.dbd2 < 0:
            raise ValueError(f"dbd1: the deadband [dbd1, dbd2] must contain 0, got "
                             f"[{self.dbd1}, {self.dbd2}]")
        if self.iolim >= 0:
            raise bad("iolim", "must be < 0")
        if self.p_min < 0:
            raise bad("p_min", "must be >= 0 (the active current command is >= 0)")
        for xs, ys in (("vq_points", "iq_points"), ("vp_points", "ip_points")):
            x, y = getattr(self, xs), getattr(self, ys)
            if len(x) < 2 or len(x) != len(y):
                raise bad(ys, f"needs as many points as {xs} (at least 2)")
            if any(b <= a for a, b in itertools.pairwise(x)):
                raise bad(xs, "must be increasing")
            if any(not math.isfinite(float(a)) for a in (*x, *y)):
                raise bad(ys, "must be finite")

    @classmethod
    def from_dict(cls, data: dict) -> GFLParams:
        """From a JSON-like dict; unknown keys are an error naming the key."""
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ValueError(f"{key}: not a GFL parameter (known: {sorted(known)})")
        data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**data)


FLEET_PARAMS = GFLParams(q_control="v", kvi=5.0, kc=0.02)
"""The renewables of a mixed fleet (``--renewables gfl``): each plant holds its bus at its
power-flow voltage, as the power flow has it (a PV unit within its Q limits), with a
plant-level integral gain ``kvi = 5`` pu current per pu voltage per s and a reactive droop
``kc = 0.02`` pu voltage per pu Q (REPC_A's ``Kc``), the other values the defaults.

Why (docs/models.md, "Renewables of a mixed fleet"): with constant ``Q`` the areas where
renewables produce most of the power lose their voltage control (ACTIVSg2000: 56 % of area
1's generation, 98 % of area 3's), and the synchronous base has an aperiodic angle mode of
the area-1 machines at +10.1 1/s (+7.4 1/s with constant-Q converters). With the default
``kvi = 40`` the voltage loops of many plants in a weak area oscillate (ACTIVSg2000: 7.6 Hz,
+11.8 1/s; +2.3 1/s with ``kvi = 10``); ``kc > 0`` removes the structural zero mode of two
integral controllers holding one bus (ACTIVSg2000: the two units at bus 1090)."""
