"""Dynamic records -> a case: match them to the case's generators, store them in ``Case.dynamics``.

The file readers (:mod:`simcore.cases.psse_dyr`) know nothing of :class:`~simcore.case.Case`
and the case knows nothing of the formats: this module joins the two, through the format-free
:class:`~simcore.dynamic_records.DynamicRecords`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from simcore.case import Case
from simcore.cases.psse_dyr import MODELS, read_dyr
from simcore.dynamic_records import DynamicRecords


def attach_dynamics(case: Case, data: DynamicRecords[Any], *, machine_models: str,
                    file_kind: str) -> Case:
    """``case`` with the records of ``data`` that match its generators in ``case.dynamics``.

    A record matches a generator with the same bus and ``machine_id`` (or the only generator
    at its bus, where the case has no machine IDs, e.g. the built-in JSON cases); records that
    match none are left out and every omission is a warning, added to ``case.notes`` too.
    ``machine_models`` (e.g. ``"GENCLS/GENROU/GENSAL"``) and ``file_kind`` (e.g. ``"DYR
    file"``) word the warning for a generator with no machine record.
    """
    name = Path(data.file).name
    at_bus: dict[int, list[str]] = {}
    for gen in case.generators:
        at_bus.setdefault(gen.bus, []).append(gen.machine_id)
    kept: list[Any] = []
    warnings = list(data.warnings)
    for rec in data.records:
        ids = at_bus.get(rec.bus, [])
        if rec.machine_id in ids:
            kept.append(rec)
        elif ids == [""]:
            kept.append(replace(rec, machine_id=""))
        else:
            warnings.append(f"{name}: line {rec.line}: {rec.model} for machine "
                            f"{rec.machine_id!r} at bus {rec.bus}: no such in-service "
                            "generator in the case; ignored")
    with_machine = {(r.bus, r.machine_id) for r in kept if r.family == "machine"}
    for gen in case.generators:
        if (gen.bus, gen.machine_id) not in with_machine:
            warnings.append(f"{name}: generator {gen.machine_id or gen.name!r} at bus "
                            f"{gen.bus} has no machine model ({machine_models}) in the "
                            f"{file_kind}")
    dynamics = DynamicRecords(data.file, tuple(kept), data.unknown, tuple(warnings))
    return replace(case, dynamics=dynamics, notes=case.notes + tuple(warnings))


DYR_MACHINE_MODELS = "/".join(m for m, cls in MODELS.items() if cls.FAMILY == "machine")
"""The DYR machine models simcore reads, in the reader's order: ``GENCLS/GENROU/GENSAL``."""


def attach_dyr(case: Case, path: str | Path) -> Case:
    """``case`` with the PSS/E DYR data of ``path`` in ``case.dynamics`` (see
    :func:`attach_dynamics`)."""
    return attach_dynamics(case, read_dyr(path), machine_models=DYR_MACHINE_MODELS,
                           file_kind="DYR file")
