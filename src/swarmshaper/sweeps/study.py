"""A study file: a base scenario, a grid of overrides and seeds, expanded into trials.

.. code-block:: toml

    scenario = "base.toml"          # relative to the study file; or an inline [scenario]
    seeds = 20                      # seeds 0..19, or a list [3, 7, 11]
    [grid]
    protocol = ["ch2-conflict", "ch2-conflict-plus"]
    "sensing.noise_std" = [0.0, 0.1, 0.2]

Each trial is the base scenario with one value of every grid key set (quoted
dotted keys name nested tables: ``"robots.count"`` is ``[robots] count``)
and its seed.  Its key is a hash of the resolved scenario, the seed and the
package version, so the same trial of a later run is found in the database
and a changed scenario or a new version is a new trial (docs/sweeps.md).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmshaper.errors import InputError
from swarmshaper.tomlfile import read_toml

__all__ = ["Study", "Trial", "load_study", "study_from_dict"]

#: the largest number of trials one study may expand to (a guard, not a need)
MAX_TRIALS = 1_000_000
_KEYS = ("name", "scenario", "seeds", "grid")


@dataclass(frozen=True)
class Trial:
    """One run of a study.

    Attributes
    ----------
    key
        Hex SHA-256 of the resolved scenario, the seed and the package version.
    seed
        The run's seed.
    params
        The grid values of this trial, by grid key (JSON-able).
    raw
        The resolved scenario (a dict as parsed from TOML, with ``seed``).
    """

    key: str
    seed: int
    params: dict[str, Any]
    raw: dict[str, Any]


@dataclass(frozen=True)
class Study:
    """A parsed study: its name, where relative paths resolve, and its trials."""

    name: str
    base_dir: str
    trials: tuple[Trial, ...]


def _set(raw: dict[str, Any], dotted: str, value: Any, field: str) -> None:
    parts = dotted.split(".")
    if any(not p for p in parts):
        raise InputError(field, "a grid key is a dotted path of table names, like robots.count")
    node = raw
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise InputError(field, f"'{p}' is a value in the scenario, not a table")
        node = nxt
    node[parts[-1]] = value


def _seeds(value: Any) -> list[int]:
    if isinstance(value, bool) or not isinstance(value, int | list):
        raise InputError("seeds", "must be a count (integer >= 1) or a list of seeds")
    if isinstance(value, int):
        if not 1 <= value <= MAX_TRIALS:
            raise InputError("seeds", f"must be between 1 and {MAX_TRIALS}")
        return list(range(value))
    if not value:
        raise InputError("seeds", "name at least one seed")
    out = []
    for k, s in enumerate(value):
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**63:
            raise InputError(f"seeds[{k}]", "a seed is an integer, 0 <= seed < 2**63")
        out.append(int(s))
    if len(set(out)) != len(out):
        raise InputError("seeds", "lists a seed twice")
    return out


def versioned_key(fields: dict[str, Any]) -> str:
    """Hex SHA-256 of ``fields`` with the package version, as canonical JSON."""
    from swarmshaper import __version__

    text = json.dumps(
        {**fields, "version": __version__},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=False,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def trial_key(raw: dict[str, Any], seed: int) -> str:
    """The trial's key: its resolved scenario and seed, with the package version."""
    return versioned_key({"scenario": raw, "seed": int(seed)})


def study_from_dict(data: dict[str, Any], base_dir: str | Path = ".") -> Study:
    """Validate a study (as parsed from TOML) and expand its trials.

    Every trial's scenario is validated here, before anything runs, so a bad
    grid value stops the sweep at once (an :class:`InputError` naming the
    trial's grid values and the scenario field).
    """
    from swarmshaper.scenario import scenario_from_dict

    if not isinstance(data, dict):
        raise InputError("study", "must be a table")
    for k in data:
        if k not in _KEYS:
            raise InputError(k, f"unknown key; valid: {', '.join(_KEYS)}")
    base = Path(base_dir)
    name = data.get("name", "study")
    if not isinstance(name, str):
        raise InputError("name", "must be a string")
    sc = data.get("scenario")
    if isinstance(sc, str):
        path = base / sc
        if not path.is_file():
            raise InputError("scenario", f"no scenario file '{sc}' (relative to the study file)")
        scenario = read_toml(path)
        scen_dir = path.parent
    elif isinstance(sc, dict):
        scenario, scen_dir = sc, base
    else:
        raise InputError("scenario", "required: a scenario file name or a [scenario] table")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("grid", "must be a table of lists")
    axes: list[tuple[str, list[Any]]] = []
    for key, values in grid.items():
        field = f'grid."{key}"'
        if not isinstance(values, list) or not values:
            raise InputError(field, "must be a non-empty list of values")
        if key == "seed":
            raise InputError(field, "give seeds with the top-level 'seeds' key")
        axes.append((key, values))
    seeds = _seeds(data.get("seeds", 1))
    total = math.prod(len(v) for _, v in axes) * len(seeds)
    if total > MAX_TRIALS:
        raise InputError("grid", f"expands to {total} trials, above the limit of {MAX_TRIALS}")
    trials = []
    seen: set[str] = set()
    for combo in itertools.product(*(v for _, v in axes)):
        params = {k: v for (k, _), v in zip(axes, combo, strict=True)}
        raw0 = copy.deepcopy(scenario)
        for k, v in params.items():
            _set(raw0, k, copy.deepcopy(v), f'grid."{k}"')
        for s in seeds:
            raw = dict(raw0, seed=s)
            try:
                scenario_from_dict(copy.deepcopy(raw), base_dir=scen_dir)
            except InputError as e:
                where = ", ".join(f"{k} = {json.dumps(v)}" for k, v in params.items())
                raise InputError(
                    e.field, f"{e.problem} (in the trial {where or 'of the base'}, seed {s})"
                ) from None
            key = trial_key(raw, s)
            if key in seen:
                raise InputError("grid", "two grid values give the same trial")
            seen.add(key)
            trials.append(Trial(key, s, params, raw))
    return Study(name=name, base_dir=str(scen_dir), trials=tuple(trials))


def load_study(path: str | Path) -> Study:
    """Read, validate and expand a study file (InputError naming the file and field)."""
    path = Path(path)
    data = read_toml(path)
    try:
        return study_from_dict(data, base_dir=path.parent)
    except InputError as e:
        raise InputError(e.field, e.problem, e.file or str(path)) from None
