"""Steps 2-3 as in the paper: the full arrangement of cube planes and the sub-cube graph.

Kept for reproducing the paper's counts and for checking the implicit search against it. The
arrangement's size is counted before anything is built; past ``limit`` it raises
ProblemTooLarge.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from .errors import ProblemTooLarge
from .model import Boxes
from .search import BoxPath
from .validate import Endpoints

if TYPE_CHECKING:
    import networkx as nx

S_NODE, T_NODE = -1, -2


def _planes(boxes: Boxes) -> list[np.ndarray]:
    return [np.unique(np.concatenate([boxes.lower[:, a], boxes.upper[:, a]])) for a in range(3)]


def count_subcubes(boxes: Boxes) -> int:
    """Number of sub-cubes the full arrangement splits the cubes into."""
    planes = _planes(boxes)
    total = np.ones(len(boxes), dtype=np.int64)
    for a in range(3):
        lo = np.searchsorted(planes[a], boxes.lower[:, a])
        hi = np.searchsorted(planes[a], boxes.upper[:, a])
        total *= hi - lo
    return int(total.sum())


def subcubes(boxes: Boxes, limit: int, min_width: float = 0.0) -> tuple[Boxes, np.ndarray]:
    """Split every cube along every plane crossing it.

    Returns the sub-cubes (set_index = parent cube) and their grid indices (M, 3) into the
    global sorted plane lists, which decide compatibility. Slivers thinner than ``min_width``
    (from nearly coincident planes of different cubes) are dropped: a shared projection that
    thin is no usable footpad segment, and the implicit search ignores it the same way.
    """
    size = count_subcubes(boxes)
    if size > limit:
        raise ProblemTooLarge(
            "the full sub-cube arrangement",
            size,
            limit,
            "use the implicit search (arrangement 'lazy') or a smaller p",
            budget="max_subcubes",
        )
    planes = _planes(boxes)
    lows, highs, parents, cells = [], [], [], []
    for q in range(len(boxes)):
        ranges = [
            range(
                np.searchsorted(planes[a], boxes.lower[q, a]),
                np.searchsorted(planes[a], boxes.upper[q, a]),
            )
            for a in range(3)
        ]
        idx = np.array(list(itertools.product(*ranges)), dtype=np.int64).reshape(-1, 3)
        lo = np.stack([planes[a][idx[:, a]] for a in range(3)], axis=1)
        hi = np.stack([planes[a][idx[:, a] + 1] for a in range(3)], axis=1)
        keep = np.min(hi - lo, axis=1) >= min_width
        lows.append(lo[keep])
        highs.append(hi[keep])
        parents.append(np.full(int(keep.sum()), q))
        cells.append(idx[keep])
    parent = np.concatenate(parents)
    nodes = Boxes(
        np.concatenate(lows),
        np.concatenate(highs),
        parent,
        boxes.orientation[parent],
        boxes.liftable[parent],
        None if boxes.walls is None else boxes.walls[parent],
    )
    return nodes, np.concatenate(cells)


def subcube_graph(nodes: Boxes, grid: np.ndarray, ends: Endpoints, max_edges: int) -> nx.MultiGraph:
    """The paper's sub-cube graph with S and T; every edge carries the moved ``limb``.

    Sub-cubes are compatible along axis a when their grid indices agree on the other two axes;
    an edge needs limb a liftable in both. S (T) joins a sub-cube whose projection contains its
    own, on its walls (a foothold on a vertex is on one wall). Edges are keyed by the limb, as
    two sub-cubes of overlapping cubes can be compatible along several axes.
    """
    groups = []
    for a in range(3):
        others = [x for x in range(3) if x != a]
        members = np.flatnonzero(nodes.liftable[:, a])
        keys = grid[members][:, others]
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        sorted_keys = keys[order]
        breaks = np.flatnonzero(np.any(np.diff(sorted_keys, axis=0) != 0, axis=1)) + 1
        groups.append(np.split(members[order], breaks))
    # Compatible sub-cubes form cliques: count the edges before building any.
    edges = sum(g.size * (g.size - 1) // 2 for per_axis in groups for g in per_axis)
    if edges > max_edges:
        raise ProblemTooLarge(
            "the full sub-cube graph",
            edges,
            max_edges,
            "use the implicit search (arrangement 'lazy') or a smaller p",
            budget="max_graph_edges",
        )
    # Only the full arrangement needs networkx; importing it costs a CLI process 0.2 s.
    import networkx as nx

    graph = nx.MultiGraph()
    graph.add_nodes_from(range(len(nodes)))
    for a in range(3):
        for group in groups[a]:
            if group.size > 1:
                graph.add_edges_from(
                    ((u, v, a) for u, v in itertools.combinations(group.tolist(), 2)), limb=a
                )
    differ = np.flatnonzero(~ends.unmoved_at_target)
    if differ.size == 1 and ends.start_liftable[differ[0]] and ends.target_liftable[differ[0]]:
        # One limb apart: a single exchange, with no sub-cube in between.
        graph.add_edge(S_NODE, T_NODE, int(differ[0]), limb=int(differ[0]))
    # The implicit search's tolerances (pcg.search), so that both count the same exchanges:
    # a cube's end computed next to a foothold on a wall vertex still holds it.
    start_tol = np.full(3, 1e-12)
    target_tol = 1e-9 * (1 + np.abs(ends.target))
    for node, point, walls, liftable, tol in (
        (S_NODE, ends.start, ends.start_walls, ends.start_liftable, start_tol),
        (T_NODE, ends.target, ends.target_walls, ends.target_liftable, target_tol),
    ):
        graph.add_node(node)
        for a in np.flatnonzero(liftable).tolist():
            others = [x for x in range(3) if x != a]
            inside = nodes.liftable[:, a].copy()
            for x in others:
                inside &= nodes.lower[:, x] <= point[x] + tol[x]
                inside &= point[x] <= nodes.upper[:, x] + tol[x]
                if nodes.walls is not None:
                    inside &= nodes.walls[:, x] == walls[x]
            graph.add_edges_from(
                ((node, int(v), int(a)) for v in np.flatnonzero(inside)), limb=int(a)
            )
    return graph


def search_graph(graph: nx.MultiGraph, nodes: Boxes, ends: Endpoints) -> BoxPath | None:
    """Breadth-first search from S to T over the sub-cube graph.

    The state carries the limbs not moved since S: such a limb still stands on its start
    foothold, so T may only be entered when those limbs' start and target footholds agree
    (the same s on the same wall).
    """
    start = ends.start

    def same(x: int) -> bool:
        return bool(ends.unmoved_at_target[x])

    first = (S_NODE, 0b111)
    parent: dict[tuple[int, int], tuple[tuple[int, int], int]] = {first: (first, -1)}
    frontier = [first]
    while frontier:
        nxt = []
        for state in frontier:
            node, unmoved = state
            moves = list(graph.edges(node, keys=True))
            if node >= 0:
                # A limb still on its start foothold may be re-placed inside its own sub-cube:
                # the paper's graph has no self-loops, but that foothold is a point of the
                # sub-cube, not the sub-cube.
                moves += [
                    (node, node, b)
                    for b in range(3)
                    if unmoved >> b & 1 and nodes.liftable[node, b]
                ]
            for _, other, limb in moves:
                if other == S_NODE:
                    continue
                left = unmoved & ~(1 << limb)
                if other == T_NODE:
                    held = [x for x in range(3) if left >> x & 1]
                    null_move = unmoved >> limb & 1 and same(limb)
                    if all(same(x) for x in held) and not null_move:
                        return _graph_path(parent, state, limb, nodes, start)
                    continue
                key = (other, left)
                if key not in parent:
                    parent[key] = (state, limb)
                    nxt.append(key)
        frontier = nxt
    return None


def _graph_path(
    parent: dict[tuple[int, int], tuple[tuple[int, int], int]],
    last: tuple[int, int],
    final_limb: int,
    nodes: Boxes,
    start: np.ndarray,
) -> BoxPath:
    chain, limbs = [], [final_limb]
    state = last
    while state[0] != S_NODE:
        chain.append(state)
        state, limb = parent[state]
        limbs.append(limb)
    chain.reverse()
    limbs.reverse()
    idx = np.array([node for node, _ in chain], dtype=int)
    lo, hi = nodes.lower[idx].copy(), nodes.upper[idx].copy()
    point = np.array(
        [[bool(unmoved >> x & 1) for x in range(3)] for _, unmoved in chain], dtype=bool
    ).reshape(-1, 3)
    lo = np.where(point, start[None], lo)
    hi = np.where(point, start[None], hi)
    return BoxPath(lo, hi, point, nodes.set_index[idx], np.array(limbs, dtype=int))
