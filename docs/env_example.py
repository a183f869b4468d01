"""The thesis's conflict protocol against a hand-written policy, in the same environment.

Usage (from the repository root)::

    python docs/env_example.py
"""

from __future__ import annotations

import numpy as np

from swarmshaper.env import FormationEnv


def rollout(scripted, policy=None, seed: int = 1) -> tuple[float, float]:
    """Return of one run and its final formation error (m)."""
    env = FormationEnv.from_scenario(
        "examples/thesis-ch2-conflict.toml", seed=seed, max_speed=5.0, scripted=scripted
    )
    obs, _ = env.reset()
    total = 0.0
    while env.agents:
        actions = {a: policy(o) if policy else np.zeros(2) for a, o in obs.items()}
        obs, rewards, _, _, _ = env.step(actions)
        total += next(iter(rewards.values()), 0.0)
    return total, float(env._sim.measure("assignment").formation_error)


def spread(o: dict) -> np.ndarray:
    """Move away from the mean of the sensed neighbours (its own view only)."""
    d = o["neighbours"][o["mask"] == 1]
    return -0.5 * d.mean(axis=0) if len(d) else np.zeros(2)


if __name__ == "__main__":
    for name, scripted, policy in (
        ("scripted ch2-conflict", "all", None),
        ("spread policy", (), spread),
    ):
        ret, err = rollout(scripted, policy)
        print(f"{name + ':':22s} return {ret:.1f}, final formation error {err:.3f} m")
