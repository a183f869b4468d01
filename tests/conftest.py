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
