"""The compiled lazy minimax Dijkstra against hand-computed graphs and an independent union-find answer.

The bottleneck (minimax) value from node 0 to the goal set is the smallest threshold t at which node 0
and a goal node are connected by edges of cost <= t (the start's own cost included): Kruskal's
union-find over the edges sorted by their true cost gives it without any search."""
import numpy as np
import pytest

from maniskill_tooluse.robustness.search.minimax_kernel import bottleneck_dijkstra


def union_find_bottleneck(n, eu, ev, w, goal, start_cost):
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    if goal[0]:
        return start_cost
    for e in np.argsort(w, kind="stable"):
        if not np.isfinite(w[e]):
            break
        parent[find(eu[e])] = find(ev[e])
        root = find(0)
        if any(find(g) == root for g in np.flatnonzero(goal)):
            return max(start_cost, w[e])
    return np.inf


class Oracle:
    """True edge costs, revealed (and counted) only when the search asks for them."""

    def __init__(self, eu, ev, w):
        self.w = {(int(a), int(b)): float(c) for a, b, c in zip(eu, ev, w)}
        self.asked = []

    def __call__(self, us, vs):
        self.asked += [tuple(sorted((int(a), int(b)))) for a, b in zip(us, vs)]
        return np.array([self.w[tuple(sorted((int(a), int(b))))] for a, b in zip(us, vs)])


def test_hand_made_graph_routes_around_a_blocked_edge_and_a_hidden_peak():
    # 0 -1- 1 -x- 5 : the cheap route's last edge is blocked (lower bound 1.2, true inf)
    # 0 -1- 2 -3- 5 : open, peak 3.0
    # 0 -1- 3 -?- 4 -1- 5 : edge 3-4 looks cheap (lower bound 1.0) but peaks at 2.5 inside
    eu = np.array([0, 1, 0, 2, 0, 3, 4])
    ev = np.array([1, 5, 2, 5, 3, 4, 5])
    true = np.array([1.0, np.inf, 1.0, 3.0, 1.0, 2.5, 1.0])
    lower = np.array([1.0, 1.2, 1.0, 3.0, 1.0, 1.0, 1.0])
    goal = np.array([0, 0, 0, 0, 0, 1], bool)
    oracle = Oracle(eu, ev, true)
    weight = np.full(len(eu), np.nan)
    level, path, tree = bottleneck_dijkstra(eu, ev, lower, weight, goal, 0.5, np.inf, oracle, batch_max=1,
                                            heap_rows=1)   # a one-row heap: it must grow
    assert level == 2.5
    assert path.tolist() == [0, 3, 4, 5]
    assert (1, 5) in oracle.asked and (3, 4) in oracle.asked
    assert (2, 5) not in oracle.asked      # never the cheapest at the front: never checked
    assert np.isnan(weight[3]) and weight[5] == 2.5 and np.isinf(weight[1])
    # Below an incumbent of 2.5 nothing is found.
    level, path, _ = bottleneck_dijkstra(eu, ev, lower, np.full(len(eu), np.nan), goal, 0.5, 2.5, Oracle(eu, ev, true))
    assert level == np.inf and path is None


@pytest.mark.parametrize("batch_max", [1, 7, 64])
def test_random_roadmaps_match_union_find(batch_max):
    rng = np.random.default_rng(batch_max)
    for trial in range(30):
        n = int(rng.integers(20, 400))
        x = rng.random((n, 2))
        cost = rng.random(n)
        # k-nearest-neighbour edges, as the roadmap builds them
        d = np.linalg.norm(x[:, None] - x[None], axis=2)
        nn = np.argsort(d, axis=1)[:, 1:6]
        pairs = np.unique(np.sort(np.stack([np.repeat(np.arange(n), 5), nn.reshape(-1)], 1), axis=1), axis=0)
        eu, ev = pairs[:, 0], pairs[:, 1]
        lower = np.maximum(cost[eu], cost[ev])
        true = lower + rng.exponential(0.2, len(eu)) * (rng.random(len(eu)) < 0.5)
        true[rng.random(len(eu)) < 0.15] = np.inf
        goal = x[:, 0] > 0.9
        weight = np.full(len(eu), np.nan)
        known = rng.random(len(eu)) < 0.2          # some edges already checked, as after a flood
        weight[known] = true[known]
        oracle = Oracle(eu, ev, true)
        level, path, tree = bottleneck_dijkstra(eu, ev, lower, weight, goal, float(cost[0]), np.inf, oracle,
                                                batch_max=batch_max)
        ref = union_find_bottleneck(n, eu, ev, true, goal, float(cost[0]))
        assert level == ref, trial
        if path is None:
            assert np.isinf(ref)
            continue
        assert path[0] == 0 and goal[path[-1]] and tree[path].all()
        edge = {(a, b): e for e, (a, b) in enumerate(zip(eu.tolist(), ev.tolist()))}
        on_path = [edge[tuple(sorted(p))] for p in zip(path[:-1].tolist(), path[1:].tolist())]
        assert max([cost[0]] + [true[e] for e in on_path]) == level
        # Checked edges hold their true cost; the rest stay unknown.
        seen = ~np.isnan(weight)
        assert np.array_equal(weight[seen], true[seen])
        assert len(set(oracle.asked)) == len(oracle.asked)   # no edge checked twice
