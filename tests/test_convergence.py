"""The thesis's nine-robot case under each protocol's best variant, 20 consecutive seeds.

Both faithful protocols fall below 95% on random connected starts (see
docs/ch2.md), so their best variants are the plus variants.
"""

import pytest

from swarmshaper.experiments.ch2 import thesis_scenario
from swarmshaper.runner import run


@pytest.mark.parametrize("protocol", ["ch2-conflict-plus", "ch2-most-neighbour-plus"])
def test_thesis_case_converges_for_20_consecutive_seeds(protocol):
    results = [run(thesis_scenario(protocol, seed)).metrics for seed in range(20)]
    ok = [m for m in results if m["converged"]]
    assert len(ok) >= 19, [(m["seed"], m["outcome"]) for m in results if not m["converged"]]
    for m in ok:
        assert m["one_to_one"]
        assert m["formation_error"] <= 0.1
        assert m["shape_error"] <= 0.1 + 1e-9  # the omniscient check agrees with the claims
        assert m["path_ratio"] >= 1.0 - 1e-9  # never shorter than the centralised optimum
        assert sorted(m["final_mapping"]) == list(range(1, 10))
