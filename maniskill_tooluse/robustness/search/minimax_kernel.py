"""The lazy minimax Dijkstra of :mod:`.bottleneck`, compiled: a resumable state machine over a CSR roadmap.

The search needs edge checks (collision queries, in Python) in the middle of its queue processing. The
kernel therefore runs until it needs a batch of edges checked, writes the batch out and returns; the
caller checks the edges, writes their costs into ``weight`` and calls again with ``phase=RESUME``. All
state (heap, tree, levels, parents) lives in arrays owned by the caller, so a call continues exactly
where the previous one stopped.

Queue entries are rows ``(key, unchecked, w, u, v, edge)`` of a binary heap ordered lexicographically
on the first five columns — the order of the Python tuples ``(key, unchecked, w, u, v)`` the search
was first written with, so the entries leave the queue in the same order and the search makes the same
checks and returns the same path. ``edge`` rides along (it is a function of ``(u, v)``).

Codes returned: ``EXHAUSTED`` (no escaped node below the incumbent), ``FOUND`` (``state[FOUND_NODE]``
holds the escaped node entered), ``BATCH`` (``state[BATCH_SIZE]`` rows of ``batch`` = (u, v, edge)
to check), ``GROW`` (the heap needs more rows: enlarge it, copy the rows, call with ``phase=CONTINUE``).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from ..collision import numba_checker  # noqa: F401  (sets numba's on-disk cache directory before the kernels compile)

EXHAUSTED, FOUND, BATCH, GROW = 0, 1, 2, 3
START, RESUME, CONTINUE = 0, 1, 2
# Slots of the int64 ``state`` array.
HEAP_SIZE, BATCH_SIZE, FOUND_NODE, STAMP = 0, 1, 2, 3
STATE_LEN = 4


@njit(cache=True, inline="always")
def _less(h, i, j):
    for c in range(5):
        if h[i, c] != h[j, c]:
            return h[i, c] < h[j, c]
    return False


@njit(cache=True)
def _swap(h, i, j):
    for c in range(6):
        t = h[i, c]
        h[i, c] = h[j, c]
        h[j, c] = t


@njit(cache=True)
def _push(h, state, k, unchecked, w, u, v, e):
    i = state[HEAP_SIZE]
    h[i, 0] = k
    h[i, 1] = unchecked
    h[i, 2] = w
    h[i, 3] = u
    h[i, 4] = v
    h[i, 5] = e
    state[HEAP_SIZE] = i + 1
    while i > 0:
        p = (i - 1) >> 1
        if _less(h, i, p):
            _swap(h, i, p)
            i = p
        else:
            break


@njit(cache=True)
def _pop(h, state, out):
    """Move the smallest row into ``out`` (length 6) and restore the heap."""
    n = state[HEAP_SIZE] - 1
    out[:] = h[0]
    state[HEAP_SIZE] = n
    if n == 0:
        return
    h[0] = h[n]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= n:
            break
        b = a + 1
        m = b if (b < n and _less(h, b, a)) else a
        if _less(h, m, i):
            _swap(h, i, m)
            i = m
        else:
            break


@njit(cache=True)
def _enter(u, lev, par, indptr, adj, eid, weight, lower, goal, incumbent, h, state, intree, level, parent):
    """Add ``u`` to the tree at ``lev``; queue its edges to nodes outside. True if ``u`` is escaped."""
    intree[u] = 1
    level[u] = lev
    parent[u] = par
    if goal[u]:
        return True
    for j in range(indptr[u], indptr[u + 1]):
        v = adj[j]
        if intree[v]:
            continue
        e = eid[j]
        w = weight[e]
        unchecked = 0.0
        if np.isnan(w):
            w = lower[e]
            unchecked = 1.0
        k = lev if lev > w else w
        if k < incumbent:
            _push(h, state, k, unchecked, w, u, v, e)
    return False


@njit(cache=True)
def minimax_dijkstra(phase, indptr, adj, eid, weight, lower, goal, start_cost, incumbent, batch_max, max_degree,
                     h, state, intree, level, parent, mark, batch):
    """Run (or continue) the search; see the module docstring for the protocol."""
    item = np.empty(6)
    if phase == START:
        state[HEAP_SIZE] = 0
        if _enter(0, start_cost, -1, indptr, adj, eid, weight, lower, goal, incumbent, h, state, intree, level,
                  parent):
            state[FOUND_NODE] = 0
            return FOUND
    elif phase == RESUME:
        # The batch's edges were checked: queue the free ones at their true cost.
        for i in range(state[BATCH_SIZE]):
            u, v, e = batch[i, 0], batch[i, 1], batch[i, 2]
            w = weight[e]
            if w < np.inf:
                lev = level[u]
                k = lev if lev > w else w
                if k < incumbent:
                    _push(h, state, k, 0.0, w, u, v, e)
        state[BATCH_SIZE] = 0
    cap = h.shape[0]
    while state[HEAP_SIZE] > 0:
        if cap - state[HEAP_SIZE] < max_degree + 2 * batch_max + 2:
            return GROW
        _pop(h, state, item)
        k, unchecked, w = item[0], item[1], item[2]
        u, v, e = np.int64(item[3]), np.int64(item[4]), np.int64(item[5])
        if intree[v]:
            continue
        if unchecked == 0.0:
            if _enter(v, k, u, indptr, adj, eid, weight, lower, goal, incumbent, h, state, intree, level, parent):
                state[FOUND_NODE] = v
                return FOUND
            continue
        wc = weight[e]
        if not np.isnan(wc):
            # Checked meanwhile (a duplicate entry, or a speculative batch): use the true cost.
            if wc < np.inf:
                kc = k if k > wc else wc
                if kc > k:
                    _push(h, state, kc, 0.0, wc, u, v, e)
                elif _enter(v, k, u, indptr, adj, eid, weight, lower, goal, incumbent, h, state, intree, level,
                            parent):
                    state[FOUND_NODE] = v
                    return FOUND
            continue
        # Unchecked at the front: check it, with up to batch_max - 1 more unchecked entries to other
        # targets from the front of the queue (speculation: it changes which edges get checked, not the
        # answer). The other entries popped meanwhile go back.
        state[STAMP] += 1
        stamp = state[STAMP]
        nb = 0
        batch[nb, 0], batch[nb, 1], batch[nb, 2] = u, v, e
        nb += 1
        mark[v] = stamp
        # Entries popped but not taken wait at the top of the heap's array: each pop frees a row
        # there, so they never meet the heap (rows [0, size)) until they are pushed back, last first.
        nd = 0
        while nb < batch_max and state[HEAP_SIZE] > 0:
            _pop(h, state, item)
            iv = np.int64(item[4])
            if intree[iv]:
                continue
            ie = np.int64(item[5])
            if item[1] == 0.0 or mark[iv] == stamp or not np.isnan(weight[ie]):
                h[cap - 1 - nd] = item
                nd += 1
                continue
            batch[nb, 0], batch[nb, 1], batch[nb, 2] = np.int64(item[3]), iv, ie
            nb += 1
            mark[iv] = stamp
        for i in range(nd - 1, -1, -1):
            item[:] = h[cap - 1 - i]
            _push(h, state, item[0], item[1], item[2], np.int64(item[3]), np.int64(item[4]), np.int64(item[5]))
        state[BATCH_SIZE] = nb
        return BATCH
    return EXHAUSTED


def bottleneck_dijkstra(eu: np.ndarray, ev: np.ndarray, lower: np.ndarray, weight: np.ndarray, goal: np.ndarray,
                        start_cost: float, incumbent: float, check: Callable[[np.ndarray, np.ndarray], np.ndarray],
                        batch_max: int = 64, heap_rows: int | None = None):
    """Lazy minimax Dijkstra from node 0 over the undirected edges ``eu[i] -- ev[i]``.

    ``lower[i]`` is a lower bound of edge i's cost; ``weight[i]`` its cost if already checked, else NaN
    (updated in place as edges get checked); ``check(us, vs)`` returns the costs of edges us[j] -> vs[j]
    (inf when not traversable). Returns (bottleneck, node path, mask of the nodes finalized) for the
    first node with ``goal`` reached below ``incumbent``, or (inf, None, mask). ``heap_rows`` sets the
    heap's initial size (it grows on demand)."""
    n = len(goal)
    m = len(eu)
    src = np.concatenate([eu, ev])
    order = np.argsort(src, kind="stable")
    adj = np.concatenate([ev, eu])[order].astype(np.int64)
    eid = np.concatenate([np.arange(m), np.arange(m)])[order].astype(np.int64)
    deg = np.bincount(src, minlength=n)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(deg, out=indptr[1:])
    max_degree = int(deg.max()) if m else 0
    margin = max_degree + 2 * batch_max + 2
    heap = np.empty((margin + (max(2 * m, 64) if heap_rows is None else heap_rows), 6))
    state = np.zeros(STATE_LEN, np.int64)
    intree = np.zeros(n, np.uint8)
    level = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    mark = np.zeros(n, np.int64)
    batch = np.zeros((batch_max, 3), np.int64)
    goal8 = np.asarray(goal, np.uint8)
    lower = np.asarray(lower, float)
    phase = START
    while True:
        code = minimax_dijkstra(phase, indptr, adj, eid, weight, lower, goal8, float(start_cost), float(incumbent),
                                batch_max, max_degree, heap, state, intree, level, parent, mark, batch)
        if code == BATCH:
            b = batch[: state[BATCH_SIZE]]
            weight[b[:, 2]] = check(b[:, 0], b[:, 1])
            phase = RESUME
        elif code == GROW:
            bigger = np.empty((2 * len(heap) + margin, 6))
            bigger[: state[HEAP_SIZE]] = heap[: state[HEAP_SIZE]]
            heap, phase = bigger, CONTINUE
        elif code == FOUND:
            v = int(state[FOUND_NODE])
            path = [v]
            while parent[path[-1]] >= 0:
                path.append(int(parent[path[-1]]))
            return float(level[v]), np.array(path[::-1]), intree.astype(bool)
        else:
            return np.inf, None, intree.astype(bool)
