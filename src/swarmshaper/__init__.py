"""swarmshaper: formation control of localised, decentralised robot swarms."""

from swarmshaper.engine.recorder import Recording
from swarmshaper.engine.simulation import Simulation
from swarmshaper.errors import InputError
from swarmshaper.runner import RunResult, run, run_file
from swarmshaper.scenario import Scenario, load_scenario, scenario_from_dict

__all__ = [
    "InputError",
    "Recording",
    "RunResult",
    "Scenario",
    "Simulation",
    "load_scenario",
    "run",
    "run_file",
    "scenario_from_dict",
]
__version__ = "0.2.0"
