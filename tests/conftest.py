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


# -- the Chapter 3 grain repair's cases (test_ch3_plus.py, test_ch3_anchored.py) --------


@pytest.fixture(scope="module")
def lattice():
    """The Section 3.6 scalable formation, (3.26)."""
    from swarmshaper.formations.scalable import ScalableFormation

    return ScalableFormation.thesis_3_26()


@pytest.fixture(scope="module")
def rule(lattice):
    """``ch3-scalable-plus``'s grain repair on it, with the variant's defaults."""
    from swarmshaper.protocols.ch3_grain import GrainRule

    return GrainRule(lattice, tolerance=0.5, site_weight=3.0, phase_width=2.5)


def lattice_sites(lattice, coords) -> np.ndarray:
    """Lattice sites from lattice coordinates (rows of ``coords``)."""
    return np.asarray(coords, dtype=float) @ np.asarray(lattice.generators, dtype=float)
