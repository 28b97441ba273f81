"""The paper's four-scenario study as one run (issue 12): ``sm``, ``vsm``, ``vsm_coupled``,
``dvsm`` on one grid after one event, with parameter matching, ``study.json`` and an HTML report.

- :mod:`campaigns.study.setup`: the options, the case, its power flow and the event;
- :mod:`campaigns.study.scenarios`: the fleet and the converter matrices of each scenario;
- :mod:`campaigns.study.dvsm_base`: the dVSM base (a stored campaign's top configuration, or
  the shipped result of the ``dvsm`` preset);
- :mod:`campaigns.study.matching`: the root search that scales ``M, D, K``;
- :mod:`campaigns.study.results`: one scenario's JSON section from its run;
- :mod:`campaigns.study.report`: the figures and ``report.html``;
- :mod:`campaigns.study.runner`: :func:`run_study`, which ties them together.
"""

from campaigns.study.runner import SCENARIOS, StudyResult, run_study, write_study
from campaigns.study.setup import StudyError, StudyOptions

__all__ = ["SCENARIOS", "StudyError", "StudyOptions", "StudyResult", "run_study", "write_study"]
