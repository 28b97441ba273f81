"""The rightmost modes of classical ACTIVSg2000 against ANDES 2.0's EIG (issue 11, part 3).

The reference is ANDES's spectrum stored by ``validation/activsg2000_eig.py`` (which says why
every unit gets ``D = 2`` and why simcore takes ANDES's split of the reactive power among the
units of a bus); this test needs no ANDES."""

from __future__ import annotations

import json

import numpy as np

from validation.activsg2000_eig import (
    DAMPING,
    N_MODES,
    REFERENCE,
    UNDAMPED_REFERENCE,
    deviations,
    matched_deviation,
    simcore_modes,
    written_case,
)


def test_twenty_rightmost_modes_equal_andes_eig(tmp_path):
    ref = json.loads(REFERENCE.read_text())
    assert ref["damping"] == DAMPING
    theirs = np.array(ref["re"]) + 1j * np.array(ref["im"])
    raw, dyr = written_case(tmp_path)
    ours, _ = simcore_modes(raw, dyr, ref["unit_q"])
    assert ours.size == 863  # 432 machines, two states each, less the zero mode
    dev = deviations(ours, theirs, N_MODES)
    assert dev.max() <= 1e-6, dev
    # and ANDES's rightmost are ours (nothing of ANDES's is missing or extra on our side)
    assert deviations(theirs, ours, N_MODES).max() <= 1e-6
    # the check can fail: with our own split of Q at shared buses the modes move by up to 1e-3
    ours_split, _ = simcore_modes(raw, dyr)
    assert deviations(ours_split, theirs, N_MODES).max() > 1e-5


def test_every_undamped_mode_equals_andes_eig(tmp_path):
    """The records' own D = 0 (the side by side's case): every mode on the imaginary axis, so
    the whole spectra are matched one to one. Ours come from the half-size problem of
    undamped swing equations (simcore.eig_second_order); ANDES's from its full state matrix."""
    ref = json.loads(UNDAMPED_REFERENCE.read_text())
    assert ref["damping"] == 0.0
    theirs = np.array(ref["re"]) + 1j * np.array(ref["im"])
    raw, dyr = written_case(tmp_path, damping=0.0)
    ours, _ = simcore_modes(raw, dyr, ref["unit_q"])
    assert ours.size == theirs.size == 863
    assert np.max(np.abs(ours.real)) < 1e-9  # undamped: nothing to the right of the axis
    assert matched_deviation(ours, theirs) <= 1e-6
