"""PSS/E DYR dynamic data -> typed records (:class:`DyrRecord`) and per-model parameter views.

A DYR record is ``IBUS 'MODEL' ID p1 p2 ... /``: free format, fields separated by blanks or
commas, possibly over several lines, ended by ``/`` (the rest of that line is a comment).
Models read (parameters in the order of the PSS/E model library): GENCLS, GENROU, GENSAL
(machines), ESDC1A, IEEEX1 (exciters), TGOV1 (governor), IEEEST (stabiliser). Any other
record is kept as an :class:`~simcore.dynamic_records.UnknownRecord` with its name and line
and reported in ``warnings``: never dropped silently. :func:`read_dyr` returns the format-free
:class:`~simcore.dynamic_records.DynamicRecords` (of :class:`DyrRecord`); this module knows
nothing of :class:`~simcore.case.Case`. Parameters stay as the file gives them (pu on
the machine base ``MBASE``, times in s); mapping them to simcore's models is the machine
models' job (:func:`mapping_warning` words the warning they give).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import ClassVar

from simcore.cases.errors import CaseFileError, parse_float, parse_int
from simcore.cases.tokens import split_line
from simcore.dynamic_records import DynamicRecords, UnknownRecord


def _p(symbol: str, unit: str = "pu") -> float:
    """A model parameter with its PSS/E symbol and unit (field metadata)."""
    return field(metadata={"symbol": symbol, "unit": unit})  # type: ignore[return-value]


class ModelParams:
    """Base of the per-model views: fields in PSS/E order; ``MODEL`` and ``FAMILY`` name it."""

    MODEL: ClassVar[str]
    FAMILY: ClassVar[str]

    @classmethod
    def symbols(cls) -> tuple[str, ...]:
        return tuple(f.metadata["symbol"] for f in fields(cls))  # type: ignore[arg-type]


@dataclass(frozen=True)
class GENCLS(ModelParams):
    """Classical machine: inertia ``H`` (s, on MBASE) and damping ``D`` (pu)."""

    MODEL: ClassVar[str] = "GENCLS"
    FAMILY: ClassVar[str] = "machine"
    H: float = _p("H", "s")
    D: float = _p("D")


@dataclass(frozen=True)
class GENROU(ModelParams):
    """Round-rotor machine with quadratic saturation (reactances pu on MBASE)."""

    MODEL: ClassVar[str] = "GENROU"
    FAMILY: ClassVar[str] = "machine"
    Td0_p: float = _p("T'do", "s")
    Td0_pp: float = _p("T''do", "s")
    Tq0_p: float = _p("T'qo", "s")
    Tq0_pp: float = _p("T''qo", "s")
    H: float = _p("H", "s")
    D: float = _p("D")
    Xd: float = _p("Xd")
    Xq: float = _p("Xq")
    Xd_p: float = _p("X'd")
    Xq_p: float = _p("X'q")
    Xd_pp: float = _p("X''d")
    Xl: float = _p("Xl")
    S10: float = _p("S(1.0)")
    S12: float = _p("S(1.2)")


@dataclass(frozen=True)
class GENSAL(ModelParams):
    """Salient-pole machine (``X''q = X''d``; reactances pu on MBASE)."""

    MODEL: ClassVar[str] = "GENSAL"
    FAMILY: ClassVar[str] = "machine"
    Td0_p: float = _p("T'do", "s")
    Td0_pp: float = _p("T''do", "s")
    Tq0_pp: float = _p("T''qo", "s")
    H: float = _p("H", "s")
    D: float = _p("D")
    Xd: float = _p("Xd")
    Xq: float = _p("Xq")
    Xd_p: float = _p("X'd")
    Xd_pp: float = _p("X''d")
    Xl: float = _p("Xl")
    S10: float = _p("S(1.0)")
    S12: float = _p("S(1.2)")


@dataclass(frozen=True)
class _DC1Type(ModelParams):
    """IEEE DC1 exciter data: ``Switch`` 0 = standard; saturation given by two points."""

    FAMILY: ClassVar[str] = "exciter"
    TR: float = _p("TR", "s")
    KA: float = _p("KA")
    TA: float = _p("TA", "s")
    TB: float = _p("TB", "s")
    TC: float = _p("TC", "s")
    VRMAX: float = _p("VRMAX")
    VRMIN: float = _p("VRMIN")
    KE: float = _p("KE")
    TE: float = _p("TE", "s")
    KF: float = _p("KF")
    TF1: float = _p("TF1", "s")
    Switch: float = _p("Switch", "-")
    E1: float = _p("E1")
    SE_E1: float = _p("SE(E1)")
    E2: float = _p("E2")
    SE_E2: float = _p("SE(E2)")


@dataclass(frozen=True)
class ESDC1A(_DC1Type):
    """IEEE 421.5 DC1A exciter (PSS/E ESDC1A)."""

    MODEL: ClassVar[str] = "ESDC1A"


@dataclass(frozen=True)
class IEEEX1(_DC1Type):
    """IEEE type 1 exciter (PSS/E IEEEX1), same data as ESDC1A."""

    MODEL: ClassVar[str] = "IEEEX1"


@dataclass(frozen=True)
class TGOV1(ModelParams):
    """Steam turbine-governor: droop ``R`` (pu on MBASE), valve limits, ``Dt`` damping."""

    MODEL: ClassVar[str] = "TGOV1"
    FAMILY: ClassVar[str] = "governor"
    R: float = _p("R")
    T1: float = _p("T1", "s")
    VMAX: float = _p("VMAX")
    VMIN: float = _p("VMIN")
    T2: float = _p("T2", "s")
    T3: float = _p("T3", "s")
    Dt: float = _p("Dt")


@dataclass(frozen=True)
class IEEEST(ModelParams):
    """IEEE stabiliser: input code ``ICS`` (1 speed, 2 frequency, 3 electrical power,
    4 accelerating power, 5 bus voltage, 6 its derivative) from bus ``IB`` (0 = own)."""

    MODEL: ClassVar[str] = "IEEEST"
    FAMILY: ClassVar[str] = "stabilizer"
    ICS: float = _p("ICS", "-")
    IB: float = _p("IB", "-")
    A1: float = _p("A1")
    A2: float = _p("A2")
    A3: float = _p("A3")
    A4: float = _p("A4")
    A5: float = _p("A5")
    A6: float = _p("A6")
    T1: float = _p("T1", "s")
    T2: float = _p("T2", "s")
    T3: float = _p("T3", "s")
    T4: float = _p("T4", "s")
    T5: float = _p("T5", "s")
    T6: float = _p("T6", "s")
    KS: float = _p("KS")
    LSMAX: float = _p("LSMAX")
    LSMIN: float = _p("LSMIN")
    VCU: float = _p("VCU")
    VCL: float = _p("VCL")


MODELS: dict[str, type[ModelParams]] = {
    cls.MODEL: cls for cls in (GENCLS, GENROU, GENSAL, ESDC1A, IEEEX1, TGOV1, IEEEST)
}
_INTEGER_PARAMS = {("IEEEST", "ICS"), ("IEEEST", "IB")}


@dataclass(frozen=True)
class DyrRecord:
    """A record of a known model: ``params`` in PSS/E order, ``line`` where it starts."""

    model: str
    bus: int
    machine_id: str
    params: tuple[float, ...]
    line: int

    @property
    def family(self) -> str:
        """``machine``, ``exciter``, ``governor`` or ``stabilizer``."""
        return MODELS[self.model].FAMILY

    def view(self) -> ModelParams:
        """The parameters by name (e.g. ``record.view().H``)."""
        return MODELS[self.model](*self.params)

    def named(self) -> dict[str, float]:
        """``{PSS/E symbol: value}`` in file order."""
        return dict(zip(MODELS[self.model].symbols(), self.params, strict=True))


@dataclass(frozen=True)
class _Token:
    text: str
    line: int


def _records(path: Path, text: str) -> list[list[_Token]]:
    """Token lists of the ``/``-terminated records; quotes removed from quoted tokens."""
    out: list[list[_Token]] = []
    pending: list[_Token] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        split = split_line(line)
        if split.open_quote is not None:
            raise CaseFileError(path, lineno, None, f"unclosed {split.open_quote} quote")
        pending.extend(_Token(f.strip(), lineno) for f in split.fields if f is not None)
        if split.ended:
            if pending:
                out.append(pending)
            pending = []
    if pending:
        raise CaseFileError(path, pending[0].line, f"{_model_name(pending)} record",
                            "missing '/' terminator: the file ends inside the record that "
                            f"starts on line {pending[0].line}")
    return out


def _model_name(tokens: list[_Token]) -> str:
    return tokens[1].text.upper() if len(tokens) > 1 else tokens[0].text


def read_dyr(path: str | Path) -> DynamicRecords[DyrRecord]:
    """Read a DYR file; bad numbers or counts in known records raise :class:`CaseFileError`.

    Matching the records to a case's machines is :func:`simcore.cases.attach_dynamics`.
    """
    path = Path(path)
    records: list[DyrRecord] = []
    unknown: list[UnknownRecord] = []
    warnings: list[str] = []
    seen: dict[tuple[int, str, str], int] = {}
    for tokens in _records(path, path.read_text(errors="replace")):
        start = tokens[0].line
        model = _model_name(tokens)
        if len(tokens) < 2:
            raise CaseFileError(path, start, "record", f"{tokens[0].text!r}: a record needs "
                                "at least a bus number and a model name")
        if model not in MODELS:
            unknown.append(UnknownRecord(model, tokens[0].text, start))
            try:
                int(tokens[0].text)
                why = "model not supported by simcore"
            except ValueError:
                why = f"not a PSS/E machine record (bus field {tokens[0].text!r})"
            warnings.append(f"{path.name}: line {start}: {model} record ignored ({why})")
            continue
        cls = MODELS[model]
        bus = parse_int(tokens[0].text, path, start, f"{model} IBUS")
        if len(tokens) < 3:
            raise CaseFileError(path, start, f"{model} ID", "missing machine ID")
        mid = tokens[2].text or "1"
        values = tokens[3:]
        symbols = cls.symbols()
        if len(values) != len(symbols):
            raise CaseFileError(path, start, model,
                                f"{len(values)} parameters, {len(symbols)} expected "
                                f"({', '.join(symbols)})")
        params = []
        for k, (tok, sym) in enumerate(zip(values, symbols, strict=True)):
            name = f"{model} {sym} (parameter {k + 1})"
            if (model, sym) in _INTEGER_PARAMS:
                params.append(float(parse_int(tok.text, path, tok.line, name)))
            else:
                params.append(parse_float(tok.text, path, tok.line, name))
        key = (bus, mid, cls.FAMILY)
        if key in seen:
            raise CaseFileError(path, start, model,
                                f"a second {cls.FAMILY} model for machine {mid!r} at bus "
                                f"{bus} (the first is on line {seen[key]})")
        seen[key] = start
        records.append(DyrRecord(model, bus, mid, tuple(params), start))
    return DynamicRecords(str(path), tuple(records), tuple(unknown), tuple(warnings))


def mapping_warning(record: DyrRecord, target: str, detail: str = "",
                    file: str | Path | None = None) -> str:
    """Warning text for a record mapped to a simcore model ``target`` that is not the same
    model (e.g. GENROU -> the sixth-order machine): where it came from and what changes."""
    where = f"{Path(file).name}: " if file is not None else ""
    text = (f"{where}line {record.line}: {record.model} of machine {record.machine_id!r} at "
            f"bus {record.bus} mapped to the nearest simcore model, {target}")
    return f"{text} ({detail})" if detail else text
