"""MATPOWER case files (``.m``, version 2 ``mpc`` struct) -> :class:`~simcore.case.Case`.

Read: ``mpc.baseMVA``, ``mpc.bus``, ``mpc.gen``, ``mpc.branch`` and ``mpc.bus_name`` (optional).
``mpc.gencost`` and every other field are ignored, each with a note in ``Case.notes``. Bus
numbers stay the file's own. Powers are divided by ``baseMVA`` (pu system base); ``GS, BS``
become a :class:`Shunt`, ``PD, QD`` a constant-power :class:`Load`. Rows with status 0 (gens,
branches) and isolated buses (type 4, with what is attached to them) are left out, with a note.
MATPOWER files carry no frequency: ``f_hz`` (default 60 Hz) is the caller's choice.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load, Shunt
from simcore.cases.bus_kinds import BusKindWording, reconcile_bus_kinds
from simcore.cases.errors import CaseFileError, parse_float, parse_int

BUS_COLUMNS = ("BUS_I", "BUS_TYPE", "PD", "QD", "GS", "BS", "BUS_AREA", "VM", "VA", "BASE_KV")
GEN_COLUMNS = ("GEN_BUS", "PG", "QG", "QMAX", "QMIN", "VG", "MBASE", "GEN_STATUS")
BRANCH_COLUMNS = ("F_BUS", "T_BUS", "BR_R", "BR_X", "BR_B", "RATE_A", "RATE_B", "RATE_C",
                  "TAP", "SHIFT", "BR_STATUS")
_REQUIRED = {"bus": BUS_COLUMNS, "gen": GEN_COLUMNS, "branch": BRANCH_COLUMNS}
_KINDS = {1: "pq", 2: "pv", 3: "slack"}
_ASSIGN = re.compile(r"^\s*mpc\.(\w+)\s*=\s*(.*)$")
_FUNCTION = re.compile(r"^\s*function\s+(?:\[?\s*mpc\s*\]?\s*=\s*)?(\w+)")
_IGNORED_STATEMENTS = re.compile(r"^\s*(end|return)\s*;?\s*$")


@dataclass(frozen=True)
class _Row:
    line: int
    tokens: tuple[str, ...]


@dataclass
class _Parsed:
    name: str | None
    scalars: dict[str, tuple[int, str]]
    matrices: dict[str, tuple[int, list[_Row]]]


def read_matpower(path: str | Path, f_hz: float = 60.0) -> Case:
    """Read a MATPOWER version 2 case file; raises :class:`CaseFileError` on bad content."""
    path = Path(path)
    notes: list[str] = []
    parsed = _parse(path, path.read_text(errors="replace"), notes)
    return _build_case(path, parsed, f_hz, notes)


def _strip_comment(text: str) -> str:
    """``text`` up to a ``%`` that is not inside a quoted string."""
    quote = False
    for k, ch in enumerate(text):
        if ch == "'":
            quote = not quote
        elif ch == "%" and not quote:
            return text[:k]
    return text


def _parse(path: Path, text: str, notes: list[str]) -> _Parsed:
    out = _Parsed(None, {}, {})
    lines = text.splitlines()
    k = 0
    while k < len(lines):
        lineno = k + 1
        body = _strip_comment(lines[k]).strip()
        k += 1
        if not body:
            continue
        m = _FUNCTION.match(body)
        if m and out.name is None:
            out.name = m.group(1)
            continue
        m = _ASSIGN.match(body)
        if m is None:
            if body.startswith("mpc"):
                raise CaseFileError(path, lineno, None, f"statement {body!r} is not a plain "
                                    "'mpc.FIELD = value;' assignment (not supported)")
            if not _IGNORED_STATEMENTS.match(body):
                notes.append(f"{path.name}: line {lineno}: statement {body!r} ignored")
            continue
        field, rhs = m.group(1), m.group(2).strip()
        if rhs.startswith(("[", "{")):
            close = "]" if rhs[0] == "[" else "}"
            rows, k = _read_matrix(path, lines, k, lineno, rhs[1:], close, field)
            out.matrices[field] = (lineno, rows)
        else:
            out.scalars[field] = (lineno, rhs.rstrip(";").strip())
    return out


def _read_matrix(path: Path, lines: list[str], k: int, start: int, first: str, close: str,
                 field: str) -> tuple[list[_Row], int]:
    """Rows of a ``[...]`` (or ``{...}``) literal that began on line ``start`` with ``first``;
    rows end at ``;`` or at a line end (unless the line ends with ``...``)."""
    rows: list[_Row] = []
    pending: list[str] = []
    pending_line = start
    text, lineno = first, start
    while True:
        body = _strip_comment(text)
        end = body.find(close)
        done = end >= 0
        if done:
            body = body[:end]
        continued = body.rstrip().endswith("...")
        if continued:
            body = body.rstrip()[:-3]
        parts = body.split(";")
        for j, part in enumerate(parts):
            tokens = _tokens(part)
            if tokens and not pending:
                pending_line = lineno
            pending += tokens
            row_ends = j < len(parts) - 1 or not continued
            if row_ends and pending:
                rows.append(_Row(pending_line, tuple(pending)))
                pending = []
        if done:
            return rows, k
        if k >= len(lines):
            raise CaseFileError(path, start, f"mpc.{field}",
                                f"'{close}' closing the matrix never found before end of file")
        text, lineno = lines[k], k + 1
        k += 1


def _tokens(text: str) -> list[str]:
    return re.findall(r"'[^']*'|[^\s,]+", text)


def _number_rows(path: Path, parsed: _Parsed, field: str) -> tuple[int, list[_Row]]:
    if field not in parsed.matrices:
        raise CaseFileError(path, None, f"mpc.{field}",
                            "missing (a MATPOWER version 2 case file defines mpc.bus, mpc.gen "
                            "and mpc.branch)")
    start, rows = parsed.matrices[field]
    need = _REQUIRED[field]
    for r, row in enumerate(rows, start=1):
        if len(row.tokens) < len(need):
            raise CaseFileError(path, row.line, f"mpc.{field} row {r}",
                                f"{len(row.tokens)} columns, at least {len(need)} needed "
                                f"({', '.join(need)})")
    return start, rows


class _RowReader:
    """Typed access to one matrix row: errors name the file, line, row and column."""

    def __init__(self, path: Path, field: str, r: int, row: _Row, columns: tuple[str, ...]):
        self.path, self.row, self.columns = path, row, columns
        self.where = f"mpc.{field} row {r}"

    def _field(self, col: int) -> str:
        return f"{self.where}, column {col + 1} ({self.columns[col]})"

    def num(self, col: int) -> float:
        token = self.row.tokens[col]
        if token.lower() in ("inf", "+inf", "-inf"):
            return -math.inf if token.startswith("-") else math.inf
        return parse_float(token, self.path, self.row.line, self._field(col))

    def int(self, col: int) -> int:
        return parse_int(self.row.tokens[col], self.path, self.row.line, self._field(col))

    def error(self, col: int | None, reason: str) -> CaseFileError:
        field = self._field(col) if col is not None else self.where
        return CaseFileError(self.path, self.row.line, field, reason)


def _build_case(path: Path, parsed: _Parsed, f_hz: float, notes: list[str]) -> Case:
    version = parsed.scalars.get("version")
    if version is None:
        notes.append(f"{path.name}: no mpc.version; read as version 2")
    elif version[1].strip("'\"") != "2":
        raise CaseFileError(path, version[0], "mpc.version",
                            f"{version[1]} is not supported (only version '2')")
    if "baseMVA" not in parsed.scalars:
        raise CaseFileError(path, None, "mpc.baseMVA", "missing")
    base_line, base_text = parsed.scalars["baseMVA"]
    base = parse_float(base_text, path, base_line, "mpc.baseMVA")
    if not base > 0:
        raise CaseFileError(path, base_line, "mpc.baseMVA", f"must be > 0, got {base_text}")
    for field in sorted(set(parsed.matrices) - {"bus", "gen", "branch", "bus_name"}):
        what = "generator costs are not used" if field == "gencost" else "not used by simcore"
        notes.append(f"{path.name}: line {parsed.matrices[field][0]}: mpc.{field} ignored "
                     f"({what})")
    for field in sorted(set(parsed.scalars) - {"version", "baseMVA"}):
        notes.append(f"{path.name}: line {parsed.scalars[field][0]}: mpc.{field} ignored")
    names = _bus_names(path, parsed)

    buses, loads, shunts, isolated, bus_line = _buses(path, parsed, base, names, notes)
    gens = _generators(path, parsed, base, bus_line, isolated, notes)
    branches = _branches(path, parsed, bus_line, isolated, notes)
    wording = BusKindWording(
        generator_at_pq=lambda gen: (f"{path.name}: {gen.name} at PQ bus {gen.bus}: a fixed "
                                     "P + jQ injection (PG, QG) in the power flow"),
        slack_without_generator=lambda bus: CaseFileError(
            path, bus_line[bus.number], f"mpc.bus bus {bus.number}",
            "reference bus (type 3) without an in-service generator"),
        pv_without_generator=lambda bus: (f"{path.name}: line {bus_line[bus.number]}: PV bus "
                                          f"{bus.number} has no in-service generator; "
                                          "treated as PQ"),
        no_slack=lambda: CaseFileError(path, parsed.matrices["bus"][0], "mpc.bus",
                                       "no reference bus (type 3)"),
    )
    reconcile_bus_kinds(buses, gens, wording, notes)
    try:
        return Case(name=parsed.name or path.stem, base_mva=base, f_hz=f_hz,
                    buses=tuple(buses), loads=tuple(loads), shunts=tuple(shunts),
                    generators=tuple(gens), branches=tuple(branches), notes=tuple(notes))
    except CaseError as exc:
        raise CaseFileError(path, None, None, str(exc)) from None


def _bus_names(path: Path, parsed: _Parsed) -> dict[int, str]:
    if "bus_name" not in parsed.matrices:
        return {}
    _, rows = parsed.matrices["bus_name"]
    flat = [tok.strip("'") for row in rows for tok in row.tokens]
    return dict(enumerate(flat))


def _buses(path, parsed, base, names, notes):
    _, rows = _number_rows(path, parsed, "bus")
    buses: list[Bus] = []
    loads: list[Load] = []
    shunts: list[Shunt] = []
    isolated: set[int] = set()
    bus_line: dict[int, int] = {}
    for r, row in enumerate(rows, start=1):
        rd = _RowReader(path, "bus", r, row, BUS_COLUMNS)
        number, kind = rd.int(0), rd.int(1)
        if number in bus_line or number in isolated:
            raise rd.error(0, f"bus {number} defined twice")
        if kind == 4:
            isolated.add(number)
            notes.append(f"{path.name}: line {row.line}: bus {number} is isolated (type 4); "
                         "left out with everything attached to it")
            continue
        if kind not in _KINDS:
            raise rd.error(1, f"{kind} is not a bus type (1 PQ, 2 PV, 3 reference, 4 isolated)")
        bus_line[number] = row.line
        vm, va, base_kv = rd.num(7), rd.num(8), rd.num(9)
        if not base_kv > 0:
            notes.append(f"{path.name}: line {row.line}: bus {number} has BASE_KV {base_kv}; "
                         "1 kV used")
            base_kv = 1.0
        if not vm > 0:
            raise rd.error(7, f"voltage magnitude must be > 0, got {vm}")
        area = rd.int(6)
        if area < 0:
            raise rd.error(6, f"area number must be >= 0, got {area}")
        buses.append(Bus(number, _KINDS[kind], base_kv, vm, va, names.get(r - 1, ""), area))
        pd, qd, gs, bs = rd.num(2), rd.num(3), rd.num(4), rd.num(5)
        if pd or qd:
            loads.append(Load(number, pd / base, qd / base))
        if gs or bs:
            shunts.append(Shunt(number, gs / base, bs / base))
    return buses, loads, shunts, isolated, bus_line


def _generators(path, parsed, base, bus_line, isolated, notes):
    _, rows = _number_rows(path, parsed, "gen")
    gens: list[Generator] = []
    per_bus: dict[int, int] = {}
    vg_of: dict[int, float] = {}
    for r, row in enumerate(rows, start=1):
        rd = _RowReader(path, "gen", r, row, GEN_COLUMNS)
        bus = rd.int(0)
        status = rd.num(7)
        if bus in isolated:
            notes.append(f"{path.name}: line {row.line}: generator at isolated bus {bus} "
                         "left out")
            continue
        if bus not in bus_line:
            raise rd.error(0, f"bus {bus} is not in mpc.bus")
        if status <= 0:
            notes.append(f"{path.name}: line {row.line}: generator at bus {bus} is out of "
                         "service (GEN_STATUS 0); left out")
            continue
        pg, qg, qmax, qmin, vg, mbase = (rd.num(c) for c in (1, 2, 3, 4, 5, 6))
        if not mbase > 0:
            notes.append(f"{path.name}: line {row.line}: generator at bus {bus} has MBASE "
                         f"{mbase}; baseMVA {base} used")
            mbase = base
        if not vg > 0:
            raise rd.error(5, f"voltage set-point must be > 0, got {vg}")
        if bus in vg_of and vg != vg_of[bus]:
            notes.append(f"{path.name}: line {row.line}: generators at bus {bus} have different "
                         f"VG ({vg_of[bus]}, {vg}); the last one is used")
        vg_of[bus] = vg
        per_bus[bus] = per_bus.get(bus, 0) + 1
        gens.append(Generator(
            bus=bus, p=pg / base, v_set=vg, mbase=mbase,
            q_min=qmin / base if math.isfinite(qmin) else -99.0,
            q_max=qmax / base if math.isfinite(qmax) else 99.0,
            name=f"gen {r}", q=qg / base, machine_id=str(per_bus[bus]),
        ))
    return gens


def _branches(path, parsed, bus_line, isolated, notes):
    _, rows = _number_rows(path, parsed, "branch")
    branches: list[Branch] = []
    for r, row in enumerate(rows, start=1):
        rd = _RowReader(path, "branch", r, row, BRANCH_COLUMNS)
        f, t = rd.int(0), rd.int(1)
        status = rd.num(10)
        if status <= 0:
            notes.append(f"{path.name}: line {row.line}: branch {f}-{t} is out of service "
                         "(BR_STATUS 0); left out")
            continue
        if f in isolated or t in isolated:
            notes.append(f"{path.name}: line {row.line}: branch {f}-{t} touches an isolated "
                         "bus; left out")
            continue
        for col, bus in ((0, f), (1, t)):
            if bus not in bus_line:
                raise rd.error(col, f"bus {bus} is not in mpc.bus")
        if f == t:
            raise rd.error(1, f"from and to bus are both {f}")
        rr, x, b, tap, shift = rd.num(2), rd.num(3), rd.num(4), rd.num(8), rd.num(9)
        if rr == 0.0 and x == 0.0:
            notes.append(f"{path.name}: line {row.line}: branch {f}-{t} has BR_R = BR_X = 0: "
                         "a zero-impedance branch (its buses are merged in the power flow)")
        if tap < 0:
            raise rd.error(8, f"tap ratio must be >= 0, got {tap}")
        branches.append(Branch(f, t, rr, x, b, ratio=tap, shift_deg=shift,
                               name=f"branch {r}"))
    return branches
