"""An independent, deliberately plain exact planner for the tests.

Builds the complete tangent graph with loops (no grid, no laziness, no pruning,
no shared code with ``swarmshaper.planning``) and runs networkx's Dijkstra.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np

EPS = 1e-9


def _blocked(p, q, discs, skip):
    for k, (x, y, r) in enumerate(discs):
        if k in skip:
            continue
        dx, dy = q[0] - p[0], q[1] - p[1]
        den = dx * dx + dy * dy
        t = 0.0 if den == 0 else max(0.0, min(1.0, ((x - p[0]) * dx + (y - p[1]) * dy) / den))
        if math.hypot(p[0] + t * dx - x, p[1] + t * dy - y) < r - EPS:
            return True
    return False


def _inside_other(pt, discs, own):
    return any(
        math.hypot(pt[0] - x, pt[1] - y) < r - EPS for k, (x, y, r) in enumerate(discs) if k != own
    )


def _arc_free(i, a, b, discs):
    """Is the counter-clockwise arc a -> b of circle i outside every other disc?"""
    x, y, r = discs[i]
    n = max(int((b - a) / 0.002), 2)
    for t in np.linspace(a, b, n + 1)[1:-1]:
        if _inside_other((x + r * math.cos(t), y + r * math.sin(t)), discs, i):
            return False
    return True


def reference_length(start, goal, discs) -> float:
    discs = [tuple(map(float, d)) for d in discs]
    g = nx.Graph()
    s, e = ("s",), ("g",)
    on = {i: [] for i in range(len(discs))}  # circle -> [(angle, node)]

    def add(p, node, i, ang):
        on[i].append((ang % (2 * math.pi), node))
        g.add_node(node, pos=p)

    if not _blocked(start, goal, discs, ()):
        g.add_edge(s, e, weight=math.dist(start, goal))
    for i, (x, y, r) in enumerate(discs):
        for tag, p in (("s", start), ("g", goal)):
            d = math.hypot(p[0] - x, p[1] - y)
            base = math.atan2(p[1] - y, p[0] - x)
            for sg in (1, -1):
                ang = base + sg * math.acos(r / d)
                t = (x + r * math.cos(ang), y + r * math.sin(ang))
                if _inside_other(t, discs, i) or _blocked(p, t, discs, (i,)):
                    continue
                node = (tag, i, sg)
                add(t, node, i, ang)
                g.add_edge((tag,), node, weight=math.dist(p, t))
        for j in range(i + 1, len(discs)):
            x2, y2, r2 = discs[j]
            d = math.hypot(x2 - x, y2 - y)
            beta = math.atan2(y2 - y, x2 - x)
            for s_ in (1, -1):
                c = (r - s_ * r2) / d
                if abs(c) > 1:
                    continue
                for sg in (1, -1):
                    ang = beta + sg * math.acos(c)
                    p = (x + r * math.cos(ang), y + r * math.sin(ang))
                    q = (x2 + s_ * r2 * math.cos(ang), y2 + s_ * r2 * math.sin(ang))
                    if _inside_other(p, discs, i) or _inside_other(q, discs, j):
                        continue
                    if _blocked(p, q, discs, (i, j)):
                        continue
                    u, v = ("t", i, j, s_, sg, 0), ("t", i, j, s_, sg, 1)
                    add(p, u, i, ang)
                    add(q, v, j, ang if s_ > 0 else ang + math.pi)
                    g.add_edge(u, v, weight=math.dist(p, q))
    for i, lst in on.items():
        lst.sort()
        r = discs[i][2]
        for k in range(len(lst)):
            a, u = lst[k]
            b, v = lst[(k + 1) % len(lst)]
            if k + 1 == len(lst):
                b += 2 * math.pi
            if len(lst) > 1 and _arc_free(i, a, b, discs):
                g.add_edge(u, v, weight=r * (b - a))
    try:
        return nx.dijkstra_path_length(g, s, e)
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return math.inf
