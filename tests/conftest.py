import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def thesis_map() -> np.ndarray:
    from swarmshaper.experiments.ch2 import THESIS

    return np.asarray(THESIS["objective_map"], dtype=float)


def load_json(text: str) -> dict:
    return json.loads(text)


class CliResult:
    """What a CLI run gave: the shape of ``subprocess.CompletedProcess``."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def cli_in_process(*args, cwd=None) -> CliResult:
    """``swarmshaper ARGS`` run in this process (no interpreter start-up: about a second
    saved per call).  Each test file keeps at least one run through a real
    subprocess, the console entry point as a user meets it."""
    import contextlib
    import io
    import os
    import warnings

    from swarmshaper.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    code = 0
    try:
        if cwd is not None:
            os.chdir(cwd)
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            warnings.catch_warnings(record=True) as caught,
        ):
            warnings.simplefilter("always")
            try:
                main([str(a) for a in args])
            except SystemExit as e:
                code = 0 if e.code is None else int(e.code)
    finally:
        os.chdir(here)
    # a warning would reach a real run's stderr: show it there too
    text = err.getvalue() + "".join(
        warnings.formatwarning(w.message, w.category, w.filename, w.lineno) for w in caught
    )
    return CliResult(code, out.getvalue(), text)


#: tests that take 10-50 s on the 2-core machine: started first, so that the two
#: xdist workers share them instead of one worker finishing them alone at the end
LONG_TESTS = (
    "tests/test_ch3_protocol.py::test_reproduce_small",
    "tests/test_engine_v2.py::test_chapter_2_on_two_wheeled_robots",
    "tests/test_ch5_leader_follower.py::test_twenty_random_starts",
    "tests/test_ch3_seeded.py::test_the_section_3_6_case_converges",
    "tests/test_ch3_protocol.py::test_section_3_6_plus_converges",
    "tests/test_lab_run.py::test_lab_run_cli_json_and_bad_input",
    "tests/test_ch5_leader_follower.py::test_robust_runs_still_reach_the_polygon",
    "tests/test_cli.py::test_simulate_out_writes_files",
    "tests/test_ch3_protocol.py::test_faithful_protocol_reaches_the_thesis_stop",
    "tests/test_convergence.py::test_thesis_case_converges_for_20_consecutive_seeds",
    "tests/test_engine.py::test_every_protocol_is_deterministic[ch3-scalable]",
    "tests/test_engine.py::test_translation_invariance[ch3-scalable]",
    "tests/test_lab_auth.py::test_rehearsal_under_a_forger",
    "tests/test_lab_live.py::test_rehearsal_scenario_1_live_against_lab_emulate",
)


def pytest_collection_modifyitems(config, items):
    """Long tests first (a stable sort: the rest keep their order)."""
    items.sort(key=lambda item: not item.nodeid.startswith(LONG_TESTS))
