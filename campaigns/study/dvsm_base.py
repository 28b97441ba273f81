"""The dVSM scenario's base: the top configuration of a WSCC dvsm campaign.

``--dvsm-from CAMPAIGN_ID`` reads it from the campaign store (rank 1: the stable realisation
with the lowest ``mu_ts``, resolved exactly as ``gsc.base_from`` is); without it the study
uses ``data/dvsm_base.json``, the top configuration of the shipped ``dvsm`` preset campaign
written by ``validation/dvsm_base.py`` with its provenance (no hand-picked numbers).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from campaigns.spec import BaseFrom, SpecError
from campaigns.study.scenarios import ConverterParams
from campaigns.study.setup import StudyError

SHIPPED = Path(__file__).resolve().parent / "data" / "dvsm_base.json"


def dvsm_base(campaign: str | None = None, data_dir: Path | None = None,
              shipped: Path = SHIPPED) -> tuple[ConverterParams, dict]:
    """The base matrices and their provenance (a JSON-ready dict)."""
    if campaign is None:
        return shipped_base(shipped)
    return campaign_base(campaign, data_dir)


def shipped_base(path: Path = SHIPPED) -> tuple[ConverterParams, dict]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StudyError(f"--dvsm-from: the shipped dVSM base {path} cannot be read ({exc}); "
                         "regenerate it with validation/dvsm_base.py") from None
    params = ConverterParams(np.array(data["M"], float), np.array(data["D"], float),
                             np.array(data["K"], float), bool(data["dual"]))
    prov = {k: v for k, v in data.items() if k not in ("M", "D", "K", "dual")}
    return params, {"from": "shipped", "file": path.name, **prov}


def campaign_base(campaign: str, data_dir: Path | None) -> tuple[ConverterParams, dict]:
    """Rank 1 of stored campaign ``campaign``; every converter of it must share the values."""
    from campaigns.orchestrate import store_resolver
    from storage import Store

    if data_dir is None or not Path(data_dir).is_dir():
        raise StudyError(f"--data-dir: {data_dir} is not a campaign data directory")
    store = Store.open(Path(data_dir))
    try:
        M, D, K, dual = store_resolver(store)(BaseFrom(campaign=campaign, rank=1))
        rec = store.get_campaign(campaign)
    except SpecError as exc:
        raise StudyError(f"--dvsm-from: {str(exc).removeprefix('gsc.base_from.')}") from None
    M, D, K, dual = (np.asarray(a) for a in (M, D, K, dual))
    if M.ndim == 3:
        same = all(np.allclose(a, a[0]) for a in (M, D, K)) and bool(np.all(dual == dual[0]))
        if not same:
            raise StudyError(f"--dvsm-from: campaign {campaign} draws per-device values; the "
                             "study needs one configuration for every converter")
        M, D, K, dual = M[0], D[0], K[0], dual.reshape(-1)[0]
    if not bool(dual):
        raise StudyError(f"--dvsm-from: campaign {campaign} is not a dual VSM campaign")
    params = ConverterParams(M.astype(float), D.astype(float), K.astype(float), True)
    return params, {"from": "campaign", "campaign": rec.id, "name": rec.name, "rank": 1,
                    "data_dir": str(data_dir)}
