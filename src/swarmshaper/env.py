"""A PettingZoo ``ParallelEnv`` over any scenario: train policies against the thesis's.

``FormationEnv.from_scenario("examples/thesis-ch2-conflict.toml")`` steps the
engine's own loop (the same stepper, sensors, safety stages, dynamics and
measures as ``swarmshaper simulate``); the agents' brain is replaced by the
actions given to :meth:`FormationEnv.step`.

Agents.  Every robot driven by the scenario's protocol is an agent,
``"robot_<uid>"``: all robots, or Chapter 5's followers (its leaders keep
their own brain).  Robots that join later are agents from their arrival
(``possible_agents`` holds them all); robots that leave are removed from
``agents``, as PettingZoo expects.

Observations.  Each agent observes only its own local view, as a robot's
brain does (:class:`~swarmshaper.engine.localview.LocalView`), padded or
capped to ``max_neighbours`` slots, nearest first, with a mask:

``neighbours`` ``(K, 2)``
    sensed displacements to the neighbours within R (zero in empty slots);
``mask`` ``(K,)``
    1 where a slot holds a neighbour;
``messages`` ``(K,)``
    what those neighbours announced (-1 unknown; scenarios with
    communication only, Chapter 2);
``claim`` ``(1,)``
    the robot's own current claim (map-point protocols);
``heading`` ``(1,)``, ``wheels`` ``(2,)``
    own heading and wheel speeds (two-wheeled robots);
``leaders`` ``(L, 2)``
    displacements to the leaders (Chapter 5).

Neighbours beyond the ``max_neighbours`` nearest are dropped (the mask says
how many slots are real).

Actions.  A velocity ``(2,)`` (m/s, within ``max_speed``) for velocity
dynamics; for two-wheeled robots a wheel-speed increment ``(2,)``, the
``f(k)`` of ``v(k + 1) = v(k) + f(k)`` (within the dynamics'
``max_wheel_change``).  The actions take the brains' place in the stepper
(``Simulation.step(commands=...)``), so the scenario's safety stages filter
them, and the adapter turns velocities into wheel speeds, as for a brain's
own commands.  An agent left out of the actions (or given None) runs the
scenario's protocol that step, as PettingZoo's ``parallel_api_test`` expects
of an agent that has just joined; an action for a name that is not an agent
now, or one that is not ``(2,)`` finite numbers, is refused (``ValueError``
naming the agent).

Rewards and termination.  Every agent gets the same reward each step: minus
the team's objective error, as the run's objective module defines it
(:meth:`swarmshaper.objectives.Objective.reward`: the assignment or lattice
``formation_error``, Chapters 2-4; the mean follower displacement error,
Chapter 5; the farthest robot's distance to the goal, Chapter 6), minus
``collision_penalty`` times the number of body pairs overlapping.  An agent
terminates when the scenario's stop rule holds (every robot), or when it
leaves; all truncate at ``stop.t_max``.

Scripted agents.  ``scripted`` names agents that run the scenario's own
protocol instead of their actions (``"all"``: every agent): the thesis's
protocols as scripted policies in the same environment, on the same
metrics.  Each step's ``infos[agent]["protocol_action"]`` is the action the
protocol took or would have taken there (for imitation).  With every agent
scripted, a rollout is the ``simulate`` run of the same seed
(tests/test_env.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from swarmshaper.engine.world import role_code
from swarmshaper.scenario import Scenario, load_scenario

__all__ = ["FormationEnv"]


def _agent(uid: int) -> str:
    return f"robot_{uid}"


def _uid(agent: str) -> int:
    return int(agent.rsplit("_", 1)[1])


def _action(value: Any, agent: str) -> np.ndarray:
    """An agent's action as ``(2,)`` finite floats, or ``ValueError`` naming the agent."""
    try:
        act = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"actions[{agent!r}]: must be 2 numbers, got {type(value).__name__}"
        ) from None
    if act.shape != (2,):
        raise ValueError(f"actions[{agent!r}]: must have shape (2,), got {act.shape}")
    if not np.all(np.isfinite(act)):
        raise ValueError(f"actions[{agent!r}]: must be finite, got {act.tolist()}")
    return act


class FormationEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` of one scenario (see the module docstring).

    Parameters
    ----------
    scenario
        A validated scenario.
    seed
        Overrides the scenario's seed (``reset(seed=...)`` too).
    max_neighbours
        K, the neighbour slots of an observation.
    max_speed
        Bound on velocity actions (m/s); default ``inf`` (unbounded).
    collision_penalty
        Reward per overlapping body pair.
    scripted
        Agents that run the scenario's protocol (``"all"`` or names).
    """

    metadata = {"name": "swarmshaper_formation_v0", "render_modes": [], "is_parallelizable": True}
    render_mode = None

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int | None = None,
        max_neighbours: int = 8,
        max_speed: float = float("inf"),
        collision_penalty: float = 1.0,
        scripted: str | tuple[str, ...] = (),
    ) -> None:
        if max_neighbours < 1:
            raise ValueError("max_neighbours must be at least 1")
        if not max_speed > 0:
            raise ValueError("max_speed must be positive")
        self.scenario = scenario if seed is None else scenario.with_seed(seed)
        self.max_neighbours = int(max_neighbours)
        self.max_speed = float(max_speed)
        self.collision_penalty = float(collision_penalty)
        self._scripted_spec = scripted
        self._obs_space = None
        self._act_space = None
        self._sim = None
        self._build()
        self._fresh = True  # built, not stepped: the first reset() starts it as it is
        sim = self._sim
        w = sim.world
        self._lead = role_code("leader")
        from swarmshaper.engine.events import Join

        n_join = sum(ev.size for ev in sim.events if isinstance(ev, Join))
        n0 = int(w.uid.size)
        self.possible_agents = [
            _agent(int(u)) for u, r in zip(w.uid, w.role, strict=True) if r != self._lead
        ] + [_agent(n0 + k) for k in range(n_join)]
        self.agents: list[str] = []
        # wheel-speed actions when the brain commands wheels; velocities otherwise
        # (a velocity protocol on two-wheeled robots goes through its adapter)
        self._wheeled = sim._default_brain.command == "wheels"
        self._proprio = sim.dynamics.heading(w.state) is not None
        self._has_comms = bool(sim.uses_comms)
        self._n_leaders = int(np.count_nonzero(w.role == self._lead))

    @classmethod
    def from_scenario(cls, path: str | Path, seed: int | None = None, **kw: Any) -> FormationEnv:
        """The environment of a scenario file (see :class:`FormationEnv` for ``kw``)."""
        return cls(load_scenario(path), seed=seed, **kw)

    # -- the engine ------------------------------------------------------------------
    def _build(self) -> None:
        from swarmshaper.build import build_simulation

        self._sim = build_simulation(self.scenario)

    def _scripted(self) -> set[str]:
        s = self._scripted_spec
        return set(self.possible_agents) if s == "all" else set(s)

    # -- spaces ----------------------------------------------------------------------
    def observation_space(self, agent: str):
        """The same ``Dict`` space for every agent (built once per environment)."""
        if self._obs_space is None:
            self._obs_space = self._make_observation_space()
        return self._obs_space

    def action_space(self, agent: str):
        """The same ``Box`` space for every agent (built once per environment)."""
        if self._act_space is None:
            self._act_space = self._make_action_space()
        return self._act_space

    def _make_observation_space(self):
        from gymnasium import spaces

        k = self.max_neighbours
        d: dict[str, Any] = {
            "neighbours": spaces.Box(-np.inf, np.inf, (k, 2), np.float64),
            "mask": spaces.MultiBinary(k),
            "claim": spaces.Box(-1, np.iinfo(np.int32).max, (1,), np.int64),
        }
        if self._has_comms:
            d["messages"] = spaces.Box(-1, np.iinfo(np.int32).max, (k,), np.int64)
        if self._proprio:
            d["heading"] = spaces.Box(-np.pi, np.pi, (1,), np.float64)
            d["wheels"] = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        if self._n_leaders:
            d["leaders"] = spaces.Box(-np.inf, np.inf, (self._n_leaders, 2), np.float64)
        return spaces.Dict(d)

    def _make_action_space(self):
        from gymnasium import spaces

        if self._wheeled:
            o = self._sim.dynamics.options
            bound = getattr(o, "max_wheel_change", None) or getattr(o, "max_wheel_speed", None)
            bound = float("inf") if bound is None else float(bound)
        else:
            bound = self.max_speed
        return spaces.Box(-bound, bound, (2,), np.float64)

    # -- observations and rewards ------------------------------------------------------
    def _observe(self, view) -> dict[str, np.ndarray]:
        k = self.max_neighbours
        d = np.asarray(view.displacements, dtype=float).reshape(-1, 2)
        order = np.argsort(np.hypot(d[:, 0], d[:, 1]), kind="stable")[:k]
        nb = np.zeros((k, 2))
        nb[: order.size] = d[order]
        mask = np.zeros(k, dtype=np.int8)
        mask[: order.size] = 1
        obs: dict[str, np.ndarray] = {
            "neighbours": nb,
            "mask": mask,
            "claim": np.array([int(view.own_claim)], dtype=np.int64),
        }
        if self._has_comms:
            msg = np.full(k, -1, dtype=np.int64)
            msg[: order.size] = np.asarray(view.messages)[order]
            obs["messages"] = msg
        if self._proprio:
            h = float(view.heading)
            obs["heading"] = np.array([np.angle(np.exp(1j * h))])
            obs["wheels"] = np.asarray(view.wheels, dtype=float).reshape(2)
        if self._n_leaders:
            lead = np.zeros((self._n_leaders, 2))
            z = np.asarray(view.leaders, dtype=float).reshape(-1, 2)
            lead[: z.shape[0]] = z[: self._n_leaders]
            obs["leaders"] = lead
        return obs

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        views = self._sim.views()
        return {a: self._observe(views[_uid(a)]) for a in self.agents}

    def _reward(self) -> float:
        err = self.scenario.objective.reward(self._sim)
        return -err - self.collision_penalty * self._overlaps()

    def _overlaps(self) -> int:
        w = self._sim.world
        r = w.radius
        if w.n < 2 or float(r.max(initial=0.0)) <= 0:
            return 0
        from scipy.spatial import cKDTree

        x = w.positions
        pairs = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray")
        if pairs.size == 0:
            return 0
        a, b = pairs[:, 0], pairs[:, 1]
        return int(np.count_nonzero(np.hypot(*(x[a] - x[b]).T) < r[a] + r[b]))

    # -- the ParallelEnv API ---------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start a run (``seed`` overrides the scenario's); observations and infos."""
        if seed is not None and int(seed) != self.scenario.seed:
            self.scenario = self.scenario.with_seed(int(seed))
            self._fresh = False
        if not self._fresh:  # the run built by the constructor serves the first reset
            self._build()
        self._fresh = False
        sim = self._sim
        alive = {_agent(int(u)) for u, r in zip(sim.world.uid, sim.world.role, strict=True)}
        self.agents = [a for a in self.possible_agents if a in alive]
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        """Apply one action per agent; observations, rewards, terminations,
        truncations and infos of the agents that acted.

        An agent of :attr:`agents` absent from ``actions`` (or given None)
        runs the scenario's protocol this step, as a scripted agent does:
        PettingZoo's own ``parallel_api_test`` gives no action to an agent
        that appeared during the previous step (a robot that joined).

        Raises
        ------
        TypeError
            ``actions`` is not a dict.
        ValueError
            An action for a name not in :attr:`agents` (it left, or never
            was), or an action that is not ``(2,)`` finite numbers; the
            agent is named, and the run has not moved.
        """
        sim = self._sim
        if not isinstance(actions, Mapping):
            raise TypeError(
                f"actions: must be a dict {{agent: (2,) action}}, not {type(actions).__name__}"
            )
        live = set(self.agents)
        for a in actions:
            if a not in live:
                raise ValueError(
                    f"actions[{a!r}]: not an agent of this step (env.agents: the robots "
                    "in the team now)"
                )
        scripted = self._scripted()
        views = sim.views()
        cmd: dict[int, np.ndarray] = {}
        for a in self.agents:
            if a in scripted or actions.get(a) is None:
                continue
            act = _action(actions[a], a)
            space = self.action_space(a)
            act = np.clip(act, space.low, space.high)
            if self._wheeled:
                act = np.asarray(views[_uid(a)].wheels, dtype=float) + act
            cmd[_uid(a)] = act
        acting = list(self.agents)
        rows_before = {int(u): r for r, u in enumerate(sim.world.uid.tolist())}
        info = sim.step(commands=cmd)
        protocol = sim.last_brain_command
        reward = self._reward()
        alive = {int(u) for u in sim.world.uid}
        t_max_hit = info.done and not sim.rule_holds()
        done = info.done and not t_max_hit
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        views_next = sim.views() if not info.done else None
        for a in acting:
            u = _uid(a)
            gone = u not in alive
            rewards[a] = reward
            terms[a] = bool(done or gone)
            truncs[a] = bool(t_max_hit)
            row = rows_before.get(u)
            p = None if row is None else protocol[row]
            if p is not None and self._wheeled:
                p = p - np.asarray(views[u].wheels, dtype=float)
            infos[a] = {"protocol_action": None if p is None else np.asarray(p, dtype=float)}
            if not gone:
                view = views_next[u] if views_next is not None else views[u]
                obs[a] = self._observe(view)
            else:
                obs[a] = self._observe(views[u])
        joined = [
            _agent(int(u))
            for u, r in zip(sim.world.uid, sim.world.role, strict=True)
            if r != self._lead and _agent(int(u)) not in acting
        ]
        self.agents = [] if info.done else [a for a in acting if _uid(a) in alive] + joined
        return obs, rewards, terms, truncs, infos

    def render(self) -> None:
        """No live rendering: record the run and use ``swarmshaper animate``."""
        return None

    def close(self) -> None:
        self._sim = None

    def state(self) -> np.ndarray:
        """``(n, 2)`` true positions (for a centralised critic; never an agent's observation)."""
        return self._sim.world.positions.copy()

    def recording(self):
        """The run so far as a :class:`~swarmshaper.engine.recorder.Recording`."""
        return self._sim.output().recording
