"""Compare controllers on any robot, as on hardware (``rodocp compare``).

* :mod:`~rodocp.compare.world`: the scenario and its seeded true robots;
* :mod:`~rodocp.compare.data`: the true robots' data and Koopman models, cached per robot;
* :mod:`~rodocp.compare.controllers`: what each controller is built from, by name;
* :mod:`~rodocp.compare.runs`: one closed loop as a record, and the resumable run log;
* :mod:`~rodocp.compare.summary`: the table rows;
* :mod:`~rodocp.compare.report`: ``report.md`` and its figure;
* :mod:`~rodocp.compare.comparison`: :func:`~rodocp.compare.comparison.compare`, all of it in
  one call;
* :mod:`~rodocp.compare.paper`: the paper's protocol (models fitted on the nominal robot's
  data) that the shape-control studies share.
"""

from rodocp.compare.comparison import Comparison, ComparisonError, ComparisonSettings, compare
from rodocp.compare.controllers import ALIASES, CONTROLLERS, DEFAULT_CONTROLLERS

__all__ = ["compare", "Comparison", "ComparisonSettings", "ComparisonError", "CONTROLLERS",
           "ALIASES", "DEFAULT_CONTROLLERS"]
