"""A* on a cost grid, 8-connected, with the goal projected onto the known, reachable grid.

A step between neighbouring cells costs its length times ``1 + weight * cost`` of the cell
entered (Nav2's Smac / NavFn style: traversal cost scales the distance), so the straight-line
distance is an admissible heuristic. Lethal cells (cost >= 1) are never entered; unknown cells
(NaN) cost ``unknown_cost`` when ``allow_unknown`` (Nav2's default), else are walls. A
diagonal step may not cut the corner of a blocked cell.

The target is the goal's cell when the goal lies on the grid and is free and known; otherwise
(beyond the window, as a receding horizon's local goal, or in unknown ground) the free known
cell nearest to the goal. When no path reaches the target, the search has explored everything
reachable, and the path goes to the explored cell nearest to the goal instead, provided that
cell is nearer to the goal than the start: the robot gets as close as the map allows.

A robot whose own cell is lethal (a new observation, or inflation reaching under it) may leave
through lethal cells within ``escape_cells`` of the start, at the highest traversal cost:
what Nav2 users get from footprint clearing and a recovery; without it the search is over
before it starts.
"""

from __future__ import annotations

from dataclasses import dataclass
import heapq
import math
from typing import Optional, Sequence

import numpy as np

SQRT2 = math.sqrt(2.0)
_MOVES = ((-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
          (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2))


@dataclass(frozen=True)
class SearchResult:
    """A path of (row, column) cells from the start, or none, and what it reaches.

    ``reason`` is '' for a path; else 'start_blocked', 'no_target' (no free known cell) or
    'no_progress' (nothing reachable is nearer to the goal than the start).
    """

    cells: Optional[np.ndarray]  # (K, 2) int rows, columns; None without a path
    target: Optional[tuple[int, int]]
    reaches_goal_cell: bool
    expanded: int
    reason: str = ''


def _step_costs(cost: np.ndarray, weight: float, allow_unknown: bool,
                unknown_cost: float) -> np.ndarray:
    """Return each cell's entry multiplier 1 + weight * cost; inf where it may not be entered."""
    known = np.isfinite(cost)
    entry = np.where(known, 1.0 + weight * np.where(known, cost, 0.0), np.inf)
    entry[known & (cost >= 1.0)] = np.inf
    if allow_unknown:
        entry[~known] = 1.0 + weight * unknown_cost
    return entry


def _target(free_known: np.ndarray, goal_cell: tuple[int, int],
            goal_rc: Sequence[float]) -> Optional[tuple[int, int]]:
    """Return the goal's cell if free and known, else the free known cell nearest to it."""
    n_rows, n_cols = free_known.shape
    if 0 <= goal_cell[0] < n_rows and 0 <= goal_cell[1] < n_cols and free_known[goal_cell]:
        return goal_cell
    rows, cols = np.nonzero(free_known)
    if rows.size == 0:
        return None
    best = int(np.argmin((rows - goal_rc[0]) ** 2 + (cols - goal_rc[1]) ** 2))
    return int(rows[best]), int(cols[best])


def search(cost: np.ndarray, start: tuple[int, int], goal_rc: Sequence[float],
           weight: float = 2.0, allow_unknown: bool = True,
           unknown_cost: float = 0.5, escape_cells: float = 3.0) -> SearchResult:
    """Search from ``start`` (row, column) towards ``goal_rc`` (fractional row, column).

    ``goal_rc`` may lie outside the grid. The start cell itself may be costly (the robot is
    where it is); it only has to lie on the grid.
    """
    n_rows, n_cols = cost.shape
    if not (0 <= start[0] < n_rows and 0 <= start[1] < n_cols):
        return SearchResult(None, None, False, 0, 'start_blocked')
    entry = _step_costs(cost, weight, allow_unknown, unknown_cost)
    free_known = np.isfinite(cost) & np.isfinite(entry)
    if not np.isfinite(entry[start]):
        rows, cols = np.ogrid[:n_rows, :n_cols]
        near = (rows - start[0]) ** 2 + (cols - start[1]) ** 2 <= escape_cells ** 2
        entry[near & ~np.isfinite(entry)] = 1.0 + weight
    goal_cell = (int(math.floor(goal_rc[0] + 0.5)), int(math.floor(goal_rc[1] + 0.5)))
    target = _target(free_known, goal_cell, goal_rc)
    if target is None:
        return SearchResult(None, None, False, 0, 'no_target')
    on_goal = target == goal_cell
    blocked = ~np.isfinite(entry)
    entry_list = entry.tolist()
    blocked_list = blocked.tolist()
    g = {start: 0.0}
    parent = {start: start}
    closed = set()
    tr, tc = target

    def h(r: int, c: int) -> float:
        return math.hypot(r - tr, c - tc)

    heap = [(h(*start), 0.0, start)]
    while heap:
        _, g_here, here = heapq.heappop(heap)
        if here in closed:
            continue
        closed.add(here)
        if here == target:
            return SearchResult(_trace(parent, here), target, on_goal, len(closed))
        r, c = here
        for dr, dc, length in _MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < n_rows and 0 <= nc < n_cols) or blocked_list[nr][nc]:
                continue
            if dr and dc and (blocked_list[r][nc] or blocked_list[nr][c]):
                continue  # no cutting the corner of a blocked cell
            step = g_here + length * entry_list[nr][nc]
            nxt = (nr, nc)
            if step < g.get(nxt, math.inf):
                g[nxt] = step
                parent[nxt] = here
                heapq.heappush(heap, (step + h(nr, nc), step, nxt))
    return _nearest_explored(closed, parent, start, goal_rc, free_known)


def _nearest_explored(closed: set, parent: dict, start: tuple[int, int],
                      goal_rc: Sequence[float], free_known: np.ndarray) -> SearchResult:
    """Return the path to the explored known cell nearest to the goal, if nearer than start."""
    cells = np.array([cell for cell in closed if free_known[cell]], dtype=int).reshape(-1, 2)
    start_d = math.hypot(start[0] - goal_rc[0], start[1] - goal_rc[1])
    if cells.size == 0:
        return SearchResult(None, None, False, len(closed), 'no_progress')
    d = np.hypot(cells[:, 0] - goal_rc[0], cells[:, 1] - goal_rc[1])
    best = int(np.argmin(d))
    if d[best] >= start_d - 1.0:  # at least one cell nearer, else there is no way on
        return SearchResult(None, None, False, len(closed), 'no_progress')
    end = (int(cells[best, 0]), int(cells[best, 1]))
    return SearchResult(_trace(parent, end), end, False, len(closed))


def _trace(parent: dict, end: tuple[int, int]) -> np.ndarray:
    """Return the cells from the start to ``end`` by following the parents."""
    path = [end]
    while parent[path[-1]] != path[-1]:
        path.append(parent[path[-1]])
    return np.array(path[::-1], dtype=int)
