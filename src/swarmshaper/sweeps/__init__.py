"""Sweeps: a study declared in one file, run trial by trial into a resumable database.

* :mod:`~swarmshaper.sweeps.study`: the study file and its expansion into trials;
* :mod:`~swarmshaper.sweeps.db`: the SQLite results file (schema in docs/sweeps.md);
* :mod:`~swarmshaper.sweeps.run`: running the trials not yet held, row by row.
"""

from swarmshaper.sweeps.db import SCHEMA_VERSION, ResultsDB
from swarmshaper.sweeps.run import run_trial, sweep
from swarmshaper.sweeps.study import Study, Trial, load_study, study_from_dict

__all__ = [
    "SCHEMA_VERSION",
    "ResultsDB",
    "Study",
    "Trial",
    "load_study",
    "run_trial",
    "study_from_dict",
    "sweep",
]
