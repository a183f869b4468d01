"""A role team's views keep every sensor's arrays, cut by each array's declared layout.

``ViewBatch.subset`` hands each role's brain the views of its robots only.  A
sensor the engine does not know (defined here, never registered) must reach
the team's brain whole: its per-link array cut by the team's links, its
per-robot array by the team's rows, its ragged array by each robot's run.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmshaper.engine.brain import Brain, BrainContext
from swarmshaper.engine.localview import OFFSETS, PER_LINK, PER_ROBOT, Layout, ViewBatch
from swarmshaper.engine.sensors import Sensor
from swarmshaper.engine.sensors.neighbours import SensingParams
from swarmshaper.engine.simulation import Simulation
from swarmshaper.engine.stop import StopParams


class _Tagger(Sensor):
    """A sensor unknown to the engine: one array of each layout.

    ``tag_link`` ``(E, 3)``: each link's true displacement and its index;
    ``tag_robot`` ``(n, 3)``: the row's index, its x and y; ``tags`` ragged:
    ``i % 3`` rows for row ``i``, each ``[i, j]``.  It keeps its last reading
    (and the links' offsets) so that the test can compare a team's views
    with the whole team's.
    """

    name = "tagger"
    provides = {
        "tag_link": PER_LINK,
        "tag_robot": PER_ROBOT,
        "tag_offsets": OFFSETS,
        "tags": Layout.ragged("tag_offsets"),
    }

    def read(self, ctx, rng):
        links = ctx.links
        n = ctx.positions.shape[0]
        e = links.displacement.shape[0]
        link = np.column_stack([links.displacement, np.arange(e, dtype=float)])
        robot = np.column_stack([np.arange(n, dtype=float), ctx.positions])
        counts = np.arange(n) % 3
        offsets = np.zeros(n + 1, dtype=np.intp)
        np.cumsum(counts, out=offsets[1:])
        tags = np.array([[i, j] for i in range(n) for j in range(counts[i])], float).reshape(-1, 2)
        self.last = {"tag_link": link, "tag_robot": robot, "tag_offsets": offsets, "tags": tags}
        self.link_offsets = links.offsets.copy()
        return dict(self.last)


class _Spy(Brain):
    """Stands still and keeps each batch its team's control received (test only)."""

    name = "spy"

    def __init__(self, context):
        super().__init__(context)
        self.seen: list[ViewBatch] = []

    def control(self, batch, memories, workspace):
        self.seen.append(batch)
        return np.zeros((batch.n, 2))


def _expected(full: dict[str, np.ndarray], full_offsets: np.ndarray, rows: np.ndarray):
    """The team's rows of the whole team's arrays, written out row by row."""
    link = [full["tag_link"][full_offsets[r] : full_offsets[r + 1]] for r in rows]
    off = full["tag_offsets"]
    tags = [full["tags"][off[r] : off[r + 1]] for r in rows]
    counts = [t.shape[0] for t in tags]
    return {
        "tag_link": np.concatenate(link).reshape(-1, 3),
        "tag_robot": full["tag_robot"][rows],
        "tag_offsets": np.concatenate([[0], np.cumsum(counts)]),
        "tags": np.concatenate(tags).reshape(-1, 2),
    }


def test_a_role_team_receives_every_array_of_an_unknown_sensor():
    ctx = BrainContext(sensing_range=3.0)
    rng = np.random.default_rng(4)
    start = rng.uniform(0.0, 6.0, size=(9, 2))
    roles = ["leader", "follower", "follower", "leader", "follower"] + ["follower"] * 3 + ["leader"]
    leaders, followers = _Spy(ctx), _Spy(ctx)
    tagger = _Tagger()
    sim = Simulation(
        start,
        followers,
        role=roles,
        role_brains={"leader": leaders},
        sensors=[tagger],
        sensing=SensingParams(3.0),
        rng=np.random.default_rng(0),
        stop=StopParams(rule="t-max", t_max=1.0),
    )
    lead_rows = np.flatnonzero(np.array(roles) == "leader")
    follow_rows = np.flatnonzero(np.array(roles) != "leader")
    checked = 0
    for _ in range(3):
        full = dict(tagger.last)  # the reading the coming step's views hold
        full_offsets = tagger.link_offsets
        sim.step()
        for spy, rows in ((leaders, lead_rows), (followers, follow_rows)):
            sub = spy.seen[-1]
            np.testing.assert_array_equal(sub.uid, sim.world.uid[rows])
            assert set(sub.extra) == set(full)
            want = _expected(full, full_offsets, rows)
            for name, a in want.items():
                np.testing.assert_array_equal(sub.extra[name], a, err_msg=name)
            # the per-link array stays aligned with the team's own links
            np.testing.assert_array_equal(sub.extra["tag_link"][:, :2], sub.displacements)
            checked += sub.extra["tags"].shape[0] + sub.extra["tag_link"].shape[0]
    assert checked > 0  # the teams had links and ragged rows to cut


def test_an_array_without_a_layout_is_refused():
    with pytest.raises(ValueError, match="'mystery' has no layout"):
        ViewBatch(
            uid=np.arange(2),
            offsets=np.zeros(3, np.intp),
            observer=np.empty(0, np.intp),
            displacements=np.empty((0, 2)),
            neighbour_ids=np.empty(0, np.int64),
            messages=np.empty(0, np.int64),
            own_claims=np.full(2, -1),
            extra={"mystery": np.zeros(2)},
        )


def test_a_sensor_must_declare_each_array_layout():
    with pytest.raises(TypeError, match="provides maps each array's name to its Layout"):

        class _Old(Sensor):
            provides = ("old",)
