"""PSS/E RAW power-flow files (revisions 32, 33 and 34) -> :class:`~simcore.case.Case`.

Read: the case identification (``IC, SBASE, REV, XFRRAT, NXFRAT, BASFRQ`` and two title
lines), then bus, load, fixed shunt, generator, non-transformer branch and transformer data
(two-winding; three-winding as a star around a new bus), and switched shunts (held at their
initial susceptance ``BINIT``, Mvar at 1 pu voltage, as PSS/E holds them when
switched-shunt adjustment is off). Machines keep their regulated bus ``IREG`` and their share
``RMPCT``; lines with ``|R + jX|`` below PSS/E's ``THRSHZ = 0.0001`` pu become zero-impedance
branches (``r = x = 0``). Each
section ends with a record whose first field is ``0`` (``0 / END OF ... DATA``); the file ends
with ``Q`` (or its end). Sections that do not change the power flow (areas, zones, owners,
inter-area transfers, impedance correction tables, multi-section line groupings) are skipped
with a note; sections with devices simcore cannot model (DC lines, FACTS, GNE, induction
machines, v34 switching devices) are errors.

Conventions: powers in MW/Mvar are divided by ``SBASE``; impedances are pu on the system base
(transformers with ``CZ = 2`` are converted); the transformer tap at the winding-1 side is
``t1 / t2`` and its impedance, referred there, ``Z t2^2``; loads keep their constant-current
``IP, IQ`` and constant-admittance ``YP, YQ`` parts (``q_z = -YQ``: PSS/E enters an inductive
admittance load as negative ``YQ``). Record layout per revision: see ``docs/cases.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load, Shunt
from simcore.cases.bus_kinds import BusKindWording, reconcile_bus_kinds
from simcore.cases.errors import CaseFileError, parse_float, parse_int
from simcore.cases.tokens import split_record

SUPPORTED_REVISIONS = (32, 33, 34)
THRSHZ = 1e-4  # pu: PSS/E's zero-impedance line threshold (its default)
_KINDS = {1: "pq", 2: "pv", 3: "slack"}

_SECTIONS_33 = ("bus", "load", "fixed shunt", "generator", "branch", "transformer", "area",
                "two-terminal dc", "vsc dc", "impedance correction", "multi-terminal dc",
                "multi-section line", "zone", "inter-area transfer", "owner", "facts",
                "switched shunt", "gne", "induction machine")
_SECTIONS_34 = ("bus", "load", "fixed shunt", "generator", "branch", "switching device",
                "transformer", "area", "two-terminal dc", "vsc dc", "impedance correction",
                "multi-terminal dc", "multi-section line", "zone", "inter-area transfer",
                "owner", "facts", "switched shunt", "gne", "induction machine", "substation")
REQUIRED_SECTIONS = ("bus", "load", "fixed shunt", "generator", "branch", "transformer")
SKIPPED_SECTIONS = ("area", "zone", "owner", "inter-area transfer", "impedance correction",
                    "multi-section line", "substation")
UNSUPPORTED_SECTIONS = ("two-terminal dc", "vsc dc", "multi-terminal dc", "facts", "gne",
                        "induction machine", "switching device")

# field names (0-based positions) in the order of the PSS/E manual, used in error messages
BUS_FIELDS = ("I", "NAME", "BASKV", "IDE", "AREA", "ZONE", "OWNER", "VM", "VA")
LOAD_FIELDS = ("I", "ID", "STATUS", "AREA", "ZONE", "PL", "QL", "IP", "IQ", "YP", "YQ")
SHUNT_FIELDS = ("I", "ID", "STATUS", "GL", "BL")
GEN_FIELDS_33 = ("I", "ID", "PG", "QG", "QT", "QB", "VS", "IREG", "MBASE", "ZR", "ZX", "RT",
                 "XT", "GTAP", "STAT", "RMPCT")
GEN_FIELDS_34 = ("I", "ID", "PG", "QG", "QT", "QB", "VS", "IREG", "NREG", "MBASE", "ZR", "ZX",
                 "RT", "XT", "GTAP", "STAT", "RMPCT")
BRANCH_FIELDS_33 = ("I", "J", "CKT", "R", "X", "B", "RATEA", "RATEB", "RATEC", "GI", "BI",
                    "GJ", "BJ", "ST")
BRANCH_FIELDS_34 = ("I", "J", "CKT", "R", "X", "B", "NAME", *(f"RATE{k}" for k in range(1, 13)),
                    "GI", "BI", "GJ", "BJ", "ST")
XFMR_FIELDS = (("I", "J", "K", "CKT", "CW", "CZ", "CM", "MAG1", "MAG2", "NMETR", "NAME",
                "STAT"),
               ("R1-2", "X1-2", "SBASE1-2"),
               ("WINDV1", "NOMV1", "ANG1"),
               ("WINDV2", "NOMV2"))
SWSHUNT_FIELDS_33 = ("I", "MODSW", "ADJM", "STAT", "VSWHI", "VSWLO", "SWREM", "RMPCT",
                     "RMIDNT", "BINIT")
SWSHUNT_FIELDS_34 = ("I", "MODSW", "ADJM", "STAT", "VSWHI", "VSWLO", "SWREG", "NREG", "RMPCT",
                     "RMIDNT", "BINIT")


@dataclass(frozen=True)
class RawRecord:
    """One data line: its fields (``None`` = left empty, takes the default) and line number."""

    line: int
    fields: tuple[str | None, ...]


class _Lines:
    """The file's lines with their numbers; ``@!`` header lines (v34) are skipped."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()
        self.k = 0

    def next(self) -> tuple[int, str] | None:
        while self.k < len(self.lines):
            self.k += 1
            line = self.lines[self.k - 1]
            if line.lstrip().startswith("@!"):
                continue
            return self.k, line
        return None

    @property
    def last_line(self) -> int:
        return max(len(self.lines), 1)


class _Fields:
    """Typed access to a record's fields; errors name file, line, section and field."""

    def __init__(self, path: Path, section: str, rec: RawRecord, names: tuple[str, ...]):
        self.path, self.section, self.rec, self.names = path, section, rec, names

    def _name(self, k: int) -> str:
        name = self.names[k] if k < len(self.names) else f"field {k + 1}"
        return f"{self.section} {name}"

    def _token(self, k: int) -> str | None:
        return self.rec.fields[k] if k < len(self.rec.fields) else None

    def num(self, k: int, default: float | None = None) -> float:
        return parse_float(self._token(k), self.path, self.rec.line, self._name(k), default)

    def int(self, k: int, default: int | None = None) -> int:
        return parse_int(self._token(k), self.path, self.rec.line, self._name(k), default)

    def text(self, k: int, default: str = "") -> str:
        token = self._token(k)
        return default if token is None else token.strip()

    def error(self, k: int | None, reason: str) -> CaseFileError:
        return CaseFileError(self.path, self.rec.line, self._name(k) if k is not None
                             else f"{self.section} record", reason)


@dataclass(frozen=True)
class _Header:
    sbase: float
    rev: int
    f_hz: float
    title: tuple[str, str]


def read_raw(path: str | Path) -> Case:
    """Read a PSS/E RAW file (rev 32-34); raises :class:`CaseFileError` on bad content."""
    path = Path(path)
    lines = _Lines(path, path.read_text(errors="replace"))
    notes: list[str] = []
    header = _read_header(path, lines, notes)
    order = _SECTIONS_34 if header.rev == 34 else _SECTIONS_33
    sections: dict[str, list[RawRecord]] = {}
    ended = False
    for section in order:
        records, ended = _read_section(path, lines, section, header.rev)
        sections[section] = records
        if ended:
            break
    missing = [s for s in REQUIRED_SECTIONS if s not in sections]
    if missing:
        raise CaseFileError(path, lines.last_line, f"{missing[0]} data",
                            f"section missing: the file ends before it (the {missing[0]} data "
                            "section and its '0 /' terminator are needed)")
    if not ended:
        rest = lines.next()
        while rest is not None and not rest[1].strip():
            rest = lines.next()
        if rest is not None and rest[1].strip().upper() != "Q":
            notes.append(f"{path.name}: line {rest[0]}: data after the last known section "
                         "ignored")
    for section, records in sections.items():
        if section in UNSUPPORTED_SECTIONS and records:
            raise CaseFileError(path, records[0].line, f"{section} data",
                                f"{len(records)} record(s): {section} devices are not "
                                "supported by simcore")
        if section in SKIPPED_SECTIONS and records:
            span = (f"line {records[0].line}" if len(records) == 1
                    else f"lines {records[0].line}-{records[-1].line}")
            notes.append(f"{path.name}: {span}: {len(records)} {section} record(s) skipped "
                         "(not used by the power flow)")
    return _build_case(path, header, sections, notes)


def _read_header(path: Path, lines: _Lines, notes: list[str]) -> _Header:
    first = lines.next()
    if first is None:
        raise CaseFileError(path, 1, "case identification", "empty file")
    lineno, text = first
    rec = RawRecord(lineno, tuple(split_record(text)))
    fd = _Fields(path, "case identification", rec, ("IC", "SBASE", "REV", "XFRRAT", "NXFRAT",
                                                    "BASFRQ"))
    ic = fd.int(0, 0)
    if ic != 0:
        raise fd.error(0, f"IC = {ic}: change files (IC = 1) are not supported, only a "
                       "complete case (IC = 0)")
    sbase = fd.num(1, 100.0)
    if not sbase > 0:
        raise fd.error(1, f"must be > 0, got {sbase}")
    if fd._token(2) is None:
        raise fd.error(2, "missing: the revision must be given (32, 33 or 34)")
    rev = fd.int(2)
    if rev not in SUPPORTED_REVISIONS:
        raise fd.error(2, f"revision {rev} is not supported (only {SUPPORTED_REVISIONS})")
    if fd._token(5) is None:
        notes.append(f"{path.name}: line {lineno}: no BASFRQ; 60 Hz used")
    f_hz = fd.num(5, 60.0)
    if not f_hz > 0:
        raise fd.error(5, f"must be > 0, got {f_hz}")
    title = []
    for _ in range(2):
        nxt = lines.next()
        if nxt is None:
            raise CaseFileError(path, lines.last_line, "title",
                                "the file ends inside the two title lines")
        title.append(nxt[1].strip())
    return _Header(sbase, rev, f_hz, (title[0], title[1]))


def _record_lines(section: str, first: list[str | None], rev: int) -> int:
    """Lines per record of ``section``, given the fields of its first line."""
    if section == "transformer":
        k = first[2] if len(first) > 2 else None
        return 4 if k in (None, "0") else 5
    if section in ("two-terminal dc", "vsc dc"):
        return 3
    return 1


def _read_section(path: Path, lines: _Lines, section: str,
                  rev: int) -> tuple[list[RawRecord], bool]:
    """Records up to the section's ``0`` terminator; ``True`` when the file ended (``Q`` or
    end of file) in place of the terminator's next section."""
    records: list[RawRecord] = []
    in_table = False  # v34 impedance correction: inside a table (it ends with T, F = 0, 0, 0)
    while True:
        nxt = lines.next()
        fields = split_record(nxt[1]) if nxt is not None else []
        if nxt is None or (fields and fields[0] is not None and fields[0].upper() == "Q"):
            if section in REQUIRED_SECTIONS:
                where = nxt[0] if nxt is not None else lines.last_line
                raise CaseFileError(path, where, f"{section} data",
                                    f"missing section terminator: the file ends before the "
                                    f"'0 /' record that closes the {section} data")
            if records:
                raise CaseFileError(path, records[-1].line, f"{section} data",
                                    "missing section terminator: the file ends before the "
                                    f"'0 /' record that closes the {section} data")
            return records, True
        lineno = nxt[0]
        if not fields:
            continue  # blank or comment-only line
        if section == "impedance correction" and rev == 34:
            records.append(RawRecord(lineno, tuple(fields)))
            if not in_table and fields[0] is not None and fields[0].strip() == "0":
                records.pop()
                return records, False
            in_table = not _ends_table(fields)
            continue
        if fields[0] is not None and fields[0].strip() == "0":
            return records, False
        n_lines = _record_lines(section, fields, rev)
        if n_lines == 1 or section == "multi-terminal dc":
            records.append(RawRecord(lineno, tuple(fields)))  # multi-terminal dc: refused later
            continue
        parts = [RawRecord(lineno, tuple(fields))]
        for j in range(1, n_lines):
            more = lines.next()
            if more is None:
                raise CaseFileError(path, lines.last_line, f"{section} data",
                                    f"record starting on line {lineno} needs {n_lines} lines; "
                                    f"the file ends after {j}")
            parts.append(RawRecord(more[0], tuple(split_record(more[1]))))
        records.append(_MultiLine(lineno, parts[0].fields, tuple(parts)))


def _ends_table(fields: list[str | None]) -> bool:
    """A v34 impedance correction line whose last three values are zero ends its table."""
    tail = [f for f in fields if f is not None][-3:]
    try:
        return len(tail) == 3 and all(float(f) == 0.0 for f in tail)
    except ValueError:
        return False


@dataclass(frozen=True)
class _MultiLine(RawRecord):
    """A record over several lines (transformers): ``parts[j]`` is line ``j`` of it."""

    parts: tuple[RawRecord, ...] = ()


def _build_case(path: Path, header: _Header, sections: dict[str, list[RawRecord]],
                notes: list[str]) -> Case:
    sb = header.sbase
    name = path.name
    buses, bus_line, isolated = _buses(path, sections["bus"], notes)
    loads: list[Load] = []
    shunts: list[Shunt] = []

    def attached(fd: _Fields, k: int, what: str) -> int | None:
        """The bus of an element, or None (with a note) when it sits on an isolated bus."""
        bus = abs(fd.int(k))
        if bus in isolated:
            notes.append(f"{name}: line {fd.rec.line}: {what} at isolated bus {bus} left out")
            return None
        if bus not in bus_line:
            raise fd.error(k, f"bus {bus} is not in the bus data")
        return bus

    for rec in sections["load"]:
        fd = _Fields(path, "load", rec, LOAD_FIELDS)
        bus = attached(fd, 0, "load")
        if bus is None:
            continue
        if fd.int(2, 1) == 0:
            notes.append(f"{name}: line {rec.line}: load {fd.text(1, '1')!r} at bus {bus} out "
                         "of service; left out")
            continue
        loads.append(Load(bus, fd.num(5, 0.0) / sb, fd.num(6, 0.0) / sb,
                          p_i=fd.num(7, 0.0) / sb, q_i=fd.num(8, 0.0) / sb,
                          p_z=fd.num(9, 0.0) / sb, q_z=-fd.num(10, 0.0) / sb))
    for rec in sections["fixed shunt"]:
        fd = _Fields(path, "fixed shunt", rec, SHUNT_FIELDS)
        bus = attached(fd, 0, "fixed shunt")
        if bus is None:
            continue
        if fd.int(2, 1) == 0:
            notes.append(f"{name}: line {rec.line}: fixed shunt at bus {bus} out of service; "
                         "left out")
            continue
        shunts.append(Shunt(bus, fd.num(3, 0.0) / sb, fd.num(4, 0.0) / sb))
    for rec in sections.get("switched shunt", []):
        names = SWSHUNT_FIELDS_34 if header.rev == 34 else SWSHUNT_FIELDS_33
        fd = _Fields(path, "switched shunt", rec, names)
        bus = attached(fd, 0, "switched shunt")
        if bus is None:
            continue
        if fd.int(3, 1) == 0:
            notes.append(f"{name}: line {rec.line}: switched shunt at bus {bus} out of "
                         "service; left out")
            continue
        binit = fd.num(len(names) - 1, 0.0)
        notes.append(f"{name}: line {rec.line}: switched shunt at bus {bus} held at BINIT = "
                     f"{binit:g} Mvar (no voltage control)")
        shunts.append(Shunt(bus, 0.0, binit / sb))
    kinds = {b.number: b.kind for b in buses}
    gens = _generators(path, header, sections["generator"], attached, kinds, notes)
    branches: list[Branch] = []
    for rec in sections["branch"]:
        br = _branch(path, header, rec, attached, shunts, notes)
        if br is not None:
            branches.append(br)
    star_number = max([*bus_line, *isolated])  # star buses of three-winding transformers
    for rec in sections["transformer"]:
        assert isinstance(rec, _MultiLine)
        brs, star = _transformer(path, header, rec, attached, buses, shunts, notes,
                                 star_number + 1)
        branches += brs
        if star is not None:
            star_number += 1
            buses.append(star)
    wording = BusKindWording(
        generator_at_pq=lambda gen: (f"{name}: machine {gen.machine_id!r} at load bus "
                                     f"{gen.bus} (IDE = 1): a fixed P + jQ injection (PG, QG) "
                                     "in the power flow"),
        slack_without_generator=lambda bus: CaseFileError(
            path, bus_line[bus.number], "bus IDE",
            f"swing bus {bus.number} (IDE = 3) has no in-service generator"),
        pv_without_generator=lambda bus: (f"{name}: line {bus_line[bus.number]}: generator "
                                          f"bus {bus.number} (IDE = 2) has no in-service "
                                          "generator; treated as a load bus"),
        no_slack=lambda: CaseFileError(path, None, "bus IDE", "no swing bus (IDE = 3)"),
    )
    reconcile_bus_kinds(buses, gens, wording, notes)
    try:
        return Case(name=path.stem, base_mva=sb, f_hz=header.f_hz, buses=tuple(buses),
                    loads=tuple(loads), shunts=tuple(shunts), generators=tuple(gens),
                    branches=tuple(branches), notes=tuple(notes))
    except CaseError as exc:
        raise CaseFileError(path, None, None, str(exc)) from None


def _buses(path: Path, records: list[RawRecord], notes: list[str]):
    buses: list[Bus] = []
    bus_line: dict[int, int] = {}
    isolated: set[int] = set()
    for rec in records:
        fd = _Fields(path, "bus", rec, BUS_FIELDS)
        number = fd.int(0)
        if number <= 0:
            raise fd.error(0, f"bus number must be > 0, got {number}")
        if number in bus_line or number in isolated:
            raise fd.error(0, f"bus {number} defined twice")
        ide = fd.int(3, 1)
        if ide == 4:
            isolated.add(number)
            notes.append(f"{path.name}: line {rec.line}: bus {number} is isolated (IDE = 4); "
                         "left out with everything attached to it")
            continue
        if ide not in _KINDS:
            raise fd.error(3, f"{ide} is not a bus type (1 load, 2 generator, 3 swing, "
                           "4 isolated)")
        base_kv = fd.num(2, 0.0)
        if not base_kv > 0:
            notes.append(f"{path.name}: line {rec.line}: bus {number} has BASKV {base_kv:g}; "
                         "1 kV used")
            base_kv = 1.0
        vm = fd.num(7, 1.0)
        if not vm > 0:
            raise fd.error(7, f"must be > 0, got {vm}")
        area = fd.int(4, 0)
        if area < 0:
            raise fd.error(4, f"area number must be >= 0, got {area}")
        bus_line[number] = rec.line
        buses.append(Bus(number, _KINDS[ide], base_kv, vm, fd.num(8, 0.0), fd.text(1), area))
    return buses, bus_line, isolated


def _generators(path: Path, header: _Header, records: list[RawRecord], attached,
                kinds: dict[int, str], notes: list[str]) -> list[Generator]:
    sb, name = header.sbase, path.name
    names = GEN_FIELDS_34 if header.rev == 34 else GEN_FIELDS_33
    off = 1 if header.rev == 34 else 0  # v34 puts NREG after IREG
    gens: list[Generator] = []
    seen: dict[tuple[int, str], int] = {}
    vs_of: dict[int, float] = {}
    for rec in records:
        fd = _Fields(path, "generator", rec, names)
        bus = attached(fd, 0, "generator")
        if bus is None:
            continue
        mid = fd.text(1, "1") or "1"
        if (bus, mid) in seen:
            raise fd.error(1, f"machine {mid!r} at bus {bus} defined twice (line "
                           f"{seen[(bus, mid)]})")
        seen[(bus, mid)] = rec.line
        if fd.int(14 + off, 1) == 0:
            notes.append(f"{name}: line {rec.line}: machine {mid!r} at bus {bus} out of "
                         "service; left out")
            continue
        reg_bus = _regulated_bus(fd, bus, mid, kinds, notes)
        rmpct = fd.num(15 + off, 100.0)
        if not rmpct > 0:
            raise fd.error(15 + off, f"must be > 0 (percent), got {rmpct:g}")
        mbase = fd.num(8 + off, sb)
        if not mbase > 0:
            raise fd.error(8 + off, f"must be > 0, got {mbase}")
        vs = fd.num(6, 1.0)
        if not vs > 0:
            raise fd.error(6, f"must be > 0, got {vs}")
        if bus in vs_of and vs != vs_of[bus]:
            notes.append(f"{name}: line {rec.line}: machines at bus {bus} have different VS "
                         f"({vs_of[bus]:g}, {vs:g}); the last one is used")
        vs_of[bus] = vs
        xt, gtap = fd.num(12 + off, 0.0), fd.num(13 + off, 1.0)
        if xt != 0.0 or gtap != 1.0:
            notes.append(f"{name}: line {rec.line}: step-up transformer data of machine "
                         f"{mid!r} at bus {bus} (RT, XT, GTAP) ignored, as in PSS/E's power "
                         "flow")
        gens.append(Generator(
            bus=bus, p=fd.num(2, 0.0) / sb, v_set=vs, mbase=mbase,
            q_min=fd.num(5, -9999.0) / sb, q_max=fd.num(4, 9999.0) / sb,
            name=f"{bus}_{mid}", q=fd.num(3, 0.0) / sb, machine_id=mid,
            r_source=fd.num(9 + off, 0.0), x_source=fd.num(10 + off, 1.0),
            reg_bus=reg_bus, rmpct=rmpct,
        ))
    return gens


def _regulated_bus(fd: _Fields, bus: int, mid: str, kinds: dict[int, str],
                   notes: list[str]) -> int:
    """``Generator.reg_bus`` from ``IREG``: 0 (the machine's own bus) or a remote bus."""
    ireg = fd.int(7, 0)
    if ireg in (0, bus):
        return 0
    where = f"{fd.path.name}: line {fd.rec.line}: machine {mid!r} at bus {bus}"
    if ireg not in kinds:
        notes.append(f"{where} regulates bus {ireg} (IREG), which is not in service; it "
                     "regulates its own bus")
        return 0
    if kinds[bus] == "slack":
        notes.append(f"{where} is at the swing bus: its IREG = {ireg} is ignored (the swing "
                     "bus holds its own voltage)")
        return 0
    return ireg


def _branch(path: Path, header: _Header, rec: RawRecord, attached, shunts: list[Shunt],
            notes: list[str]) -> Branch | None:
    v34 = header.rev == 34
    names = BRANCH_FIELDS_34 if v34 else BRANCH_FIELDS_33
    fd = _Fields(path, "branch", rec, names)
    i, j = attached(fd, 0, "branch"), attached(fd, 1, "branch")
    if i is None or j is None:
        return None
    ckt = fd.text(2, "1") or "1"
    g0 = 19 if v34 else 9  # GI
    if fd.int(g0 + 4, 1) == 0:
        notes.append(f"{path.name}: line {rec.line}: branch {i}-{j} circuit {ckt!r} out of "
                     "service; left out")
        return None
    if i == j:
        raise fd.error(1, f"both ends at bus {i}")
    r, x = fd.num(3, 0.0), fd.num(4)
    if abs(complex(r, x)) < THRSHZ:
        notes.append(f"{path.name}: line {rec.line}: branch {i}-{j} circuit {ckt!r} has |Z| "
                     f"= {abs(complex(r, x)):.3g} pu < THRSHZ = {THRSHZ:g}: a zero-impedance "
                     "line (its buses are merged in the power flow, as PSS/E does)")
        r = x = 0.0
    for bus, kg in ((i, g0), (j, g0 + 2)):
        g, b = fd.num(kg, 0.0), fd.num(kg + 1, 0.0)
        if g or b:
            shunts.append(Shunt(bus, g, b))
    return Branch(i, j, r, x, fd.num(5, 0.0), name=f"{i}-{j} {ckt}")


def _check_codes(f1: _Fields) -> tuple[int, int]:
    """``(CW, CZ)`` of a transformer record, or an error for the codes not supported."""
    cw, cz, cm = f1.int(4, 1), f1.int(5, 1), f1.int(6, 1)
    if cw not in (1, 2):
        raise f1.error(4, f"winding data code CW = {cw} is not supported (1: pu of bus base "
                       "voltage, 2: kV)")
    if cz not in (1, 2):
        raise f1.error(5, f"impedance data code CZ = {cz} is not supported (1: pu on system "
                       "base, 2: pu on winding base SBASE1-2)")
    if cm != 1:
        raise f1.error(6, f"magnetizing admittance code CM = {cm} is not supported (1: pu on "
                       "system base)")
    return cw, cz


def _impedance(f2: _Fields, k: int, cz: int, sbase: float) -> complex:
    """``R + jX`` from fields ``k, k+1`` (with the base in ``k+2`` when ``CZ = 2``), pu on
    the system base."""
    z = complex(f2.num(k, 0.0), f2.num(k + 1))
    if cz == 2:
        s_w = f2.num(k + 2, sbase)
        if not s_w > 0:
            raise f2.error(k + 2, f"must be > 0, got {s_w}")
        z *= sbase / s_w
    return z


def _ratio(fd: _Fields, cw: int, base_kv: float) -> float:
    """Winding ratio in pu of the bus base voltage (``CW = 2``: the file gives kV)."""
    t = fd.num(0, base_kv if cw == 2 else 1.0)
    if cw == 2:
        t /= base_kv
    if not t > 0:
        raise fd.error(0, f"winding ratio must be > 0, got {t}")
    return t


def _transformer(path: Path, header: _Header, rec: _MultiLine, attached, buses: list[Bus],
                 shunts: list[Shunt], notes: list[str],
                 star_number: int) -> tuple[list[Branch], Bus | None]:
    """The branches of one transformer record (and the star bus of a three-winding one)."""
    f1 = _Fields(path, "transformer", rec.parts[0], XFMR_FIELDS[0])
    if f1.int(2, 0) != 0:
        return _three_winding(path, header, rec, attached, buses, shunts, notes, star_number)
    f2, f3, f4 = (_Fields(path, "transformer", rec.parts[k], XFMR_FIELDS[k])
                  for k in range(1, 4))
    i, j = attached(f1, 0, "transformer"), attached(f1, 1, "transformer")
    if i is None or j is None:
        return [], None
    ckt = f1.text(3, "1") or "1"
    if f1.int(11, 1) == 0:
        notes.append(f"{path.name}: line {rec.line}: transformer {i}-{j} circuit {ckt!r} out "
                     "of service; left out")
        return [], None
    if i == j:
        raise f1.error(1, f"both windings at bus {i}")
    cw, cz = _check_codes(f1)
    kv = {b.number: b.base_kv for b in buses}
    z = _impedance(f2, 0, cz, header.sbase)
    t1, t2 = _ratio(f3, cw, kv[i]), _ratio(f4, cw, kv[j])
    if z == 0:
        raise f2.error(1, "R1-2 and X1-2 are both zero (not supported)")
    g, b = f1.num(7, 0.0), f1.num(8, 0.0)
    if g or b:
        shunts.append(Shunt(i, g, b))
    z *= t2 * t2
    return [Branch(i, j, z.real, z.imag, 0.0, ratio=t1 / t2, shift_deg=f3.num(2, 0.0),
                   name=f"{i}-{j} {ckt}")], None


_STAR_FORMULAS = ("(Z12 + Z31 - Z23) / 2", "(Z12 + Z23 - Z31) / 2", "(Z23 + Z31 - Z12) / 2")
_STAR_WINDINGS_OFF = {0: (0, 1, 2), 1: (), 2: (1,), 3: (2,), 4: (0,)}  # STAT -> windings out


def _three_winding(path: Path, header: _Header, rec: _MultiLine, attached, buses: list[Bus],
                   shunts: list[Shunt], notes: list[str],
                   star_number: int) -> tuple[list[Branch], Bus | None]:
    """A three-winding transformer as a star: a new bus ``star_number`` and one branch per
    winding, from its bus (tap ``WINDVk``, shift ``ANGk``) to the star (ratio 1), with the
    star impedances ``Z1 = (Z12 + Z31 - Z23) / 2`` (and cyclically)."""
    f1 = _Fields(path, "transformer", rec.parts[0], XFMR_FIELDS[0])
    if len(rec.parts) != 5:
        raise f1.error(2, "three-winding transformer record needs 5 lines")
    names2 = ("R1-2", "X1-2", "SBASE1-2", "R2-3", "X2-3", "SBASE2-3", "R3-1", "X3-1",
              "SBASE3-1", "VMSTAR", "ANSTAR")
    f2 = _Fields(path, "transformer", rec.parts[1], names2)
    fw = [_Fields(path, "transformer", rec.parts[2 + k],
                  (f"WINDV{k + 1}", f"NOMV{k + 1}", f"ANG{k + 1}")) for k in range(3)]
    ends = [attached(f1, k, "three-winding transformer") for k in range(3)]
    if any(e is None for e in ends):
        return [], None
    ckt = f1.text(3, "1") or "1"
    label = "-".join(str(e) for e in ends)
    stat = f1.int(11, 1)
    if stat not in _STAR_WINDINGS_OFF:
        raise f1.error(11, f"{stat} is not a three-winding status (0 to 4)")
    off = _STAR_WINDINGS_OFF[stat]
    if len(off) == 3:
        notes.append(f"{path.name}: line {rec.line}: transformer {label} circuit {ckt!r} out "
                     "of service; left out")
        return [], None
    if len(set(ends)) < 3:
        raise f1.error(2, f"windings at buses {label}: three different buses needed")
    cw, cz = _check_codes(f1)
    z12, z23, z31 = (_impedance(f2, k, cz, header.sbase) for k in (0, 3, 6))
    star_z = ((z12 + z31 - z23) / 2, (z12 + z23 - z31) / 2, (z23 + z31 - z12) / 2)
    kv = {b.number: b.base_kv for b in buses}
    g, b = f1.num(7, 0.0), f1.num(8, 0.0)
    if g or b:
        shunts.append(Shunt(ends[0], g, b))
    branches = []
    for k, (bus, z) in enumerate(zip(ends, star_z, strict=True)):
        if k in off:
            notes.append(f"{path.name}: line {rec.line}: winding {k + 1} of transformer "
                         f"{label} out of service (STAT = {stat})")
            continue
        if abs(z) <= 1e-9 * max(abs(z12), abs(z23), abs(z31)):
            raise CaseFileError(path, f2.rec.line, "transformer R1-2 to X3-1",
                                f"star impedance Z{k + 1} = {_STAR_FORMULAS[k]} is zero; "
                                "zero-impedance branches are not supported")
        branches.append(Branch(bus, star_number, z.real, z.imag, 0.0,
                               ratio=_ratio(fw[k], cw, kv[bus]), shift_deg=fw[k].num(2, 0.0),
                               name=f"{label} {ckt} winding {k + 1}"))
    notes.append(f"{path.name}: line {rec.line}: three-winding transformer {label} circuit "
                 f"{ckt!r} modelled as a star around new bus {star_number}")
    area = next(b.area for b in buses if b.number == ends[0])
    star = Bus(star_number, "pq", kv[ends[0]], f2.num(9, 1.0) or 1.0, f2.num(10, 0.0),
               f"star {label} {ckt}", area)
    return branches, star

