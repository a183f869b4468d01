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
