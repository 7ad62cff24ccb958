"""Routes over the move lattice: the fewest moves between two points (A*), and the table of them
between every pair of a map's vertiports, which the take-off reserve and map generation use."""

from __future__ import annotations

import functools
import heapq
import math
from typing import Sequence

from uam_torchrl.env.actions import MOVE_ACTIONS, MOVE_DIRECTIONS, Action
from uam_torchrl.env.map import VertiportMap


def route_search_limit(step_m: float, half_width_m: float) -> int:
    """Positions A* may expand before it gives up: 32 per step-sized cell of [-Γ, Γ]² (at least
    20 000). Axis and diagonal moves mix into many distinct positions per cell, so the reachable set
    grows with (2Γ / step)²; a fixed limit rejected valid small steps (dt_s = 5 s: a 149-move route
    needs about 400 000 expansions, the limit is 969 000)."""
    return max(20_000, 32 * math.ceil(2 * half_width_m / step_m) ** 2)


_COS_22_5, _SIN_22_5 = math.cos(math.pi / 8), math.sin(math.pi / 8)


def octagon_gauge(dx_m: float, dy_m: float) -> float:
    """The smallest t with (dx, dy) inside t times the regular octagon whose vertices are the eight
    unit moves: a norm in which every move has length 1, and |v| <= gauge(v) <= |v| / cos 22.5°."""
    ax, ay = abs(dx_m), abs(dy_m)
    if ay > ax:
        ax, ay = ay, ax
    return ax + ay * _SIN_22_5 / _COS_22_5  # the edge between (1, 0) and (1, 1)/√2, normal at 22.5°


def shortest_route(
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    *,
    step_m: float,
    landing_radius_m: float,
    half_width_m: float,
    max_expansions: int | None = None,
    rivals_xy: Sequence[tuple[float, float]] = (),
) -> list[Action] | None:
    """Fewest horizontal moves from ``start_xy`` to within ``landing_radius_m`` of ``goal_xy``, at a
    point no farther from ``goal_xy`` than from any of ``rivals_xy``: where LAND, which takes the
    nearest pad, lands on the goal (the other pads of the map; on a map whose landing discs do not
    overlap every point of the disc qualifies, and the condition changes nothing).

    A* over the positions reachable by the eight moves, never leaving [-Γ, Γ]². The heuristic is
    :func:`octagon_gauge`: n moves stay inside the regular octagon of circumradius n·step whose
    vertices are the moves, and the landing disc lies inside the octagon of inradius ``radius``, so
    ceil((gauge(goal - x) - radius / cos 22.5°) / step) never overestimates and changes by at most
    one per move (admissible and consistent: the route is still one of the fewest moves). It is up to
    8 % tighter than the Euclidean ceil((distance - radius) / step) off the move directions, which
    cuts the positions A* expands 10 to 100-fold (a 100-vertiport map's 9 900 routes: seconds, not
    minutes). Returns the move list, or None if no route is found within ``max_expansions`` expanded
    positions (default :func:`route_search_limit`: it grows with the number of step-sized cells).
    """
    if max_expansions is None:
        max_expansions = route_search_limit(step_m, half_width_m)
    disc_m = landing_radius_m / _COS_22_5

    # Each rival k bounds the goal's landing region by the half-plane nearer the goal than k: the
    # distance to it, (|x - goal|² - |x - k|²) / (2 |goal - k|), is a second lower bound on what is
    # left to fly (admissible: the search re-expands a position it reaches more cheaply later).
    rivals = [(rx, ry, 2 * math.hypot(rx - goal_xy[0], ry - goal_xy[1])) for rx, ry in rivals_xy]

    def remaining_steps(x: float, y: float) -> int:
        gap = octagon_gauge(goal_xy[0] - x, goal_xy[1] - y) - disc_m
        if gap < step_m:  # near the disc, where the rivals' bound can be the larger (far off, it costs only time)
            to_goal_sq = (goal_xy[0] - x) ** 2 + (goal_xy[1] - y) ** 2
            for rx, ry, twice_apart in rivals:
                gap = max(gap, (to_goal_sq - (rx - x) ** 2 - (ry - y) ** 2) / twice_apart)
        return max(0, math.ceil(gap / step_m - 1e-9))

    def key(x: float, y: float) -> tuple[int, int]:
        return round(x * 100), round(y * 100)  # centimetres: merges sums of the same moves in any order

    start = (float(start_xy[0]), float(start_xy[1]))
    frontier = [(remaining_steps(*start), remaining_steps(*start), 0, start)]
    parents: dict[tuple[int, int], tuple[tuple[int, int] | None, Action | None]] = {key(*start): (None, None)}
    best_cost = {key(*start): 0}
    expansions = 0
    while frontier and expansions < max_expansions:
        _, h, cost, (x, y) = heapq.heappop(frontier)
        node = key(x, y)
        if cost > best_cost[node]:
            continue
        if h == 0 and _lands_on_goal(x, y, goal_xy, landing_radius_m, rivals_xy):  # h = 0 inside the disc
            route: list[Action] = []
            while parents[node][0] is not None:
                node, action = parents[node]
                route.append(action)
            return route[::-1]
        expansions += 1
        for action, (dx, dy) in zip(MOVE_ACTIONS, MOVE_DIRECTIONS):
            nx, ny = x + dx * step_m, y + dy * step_m
            if abs(nx) > half_width_m or abs(ny) > half_width_m:
                continue
            child = key(nx, ny)
            if cost + 1 < best_cost.get(child, math.inf):
                best_cost[child] = cost + 1
                parents[child] = (node, action)
                nh = remaining_steps(nx, ny)
                heapq.heappush(frontier, (cost + 1 + nh, nh, cost + 1, (nx, ny)))
    return None


def _lands_on_goal(x: float, y: float, goal_xy, landing_radius_m: float, rivals_xy) -> bool:
    to_goal_m = math.hypot(goal_xy[0] - x, goal_xy[1] - y)
    return to_goal_m <= landing_radius_m and all(to_goal_m <= math.hypot(rx - x, ry - y) for rx, ry in rivals_xy)


@functools.lru_cache(maxsize=4096)  # a bank of generated cities (EnvConfig.cities) asks for hundreds
def route_steps(vertiport_map: VertiportMap, step_m: float, landing_radius_m: float) -> tuple:
    """Fewest moves between every ordered pair of vertiports (None where no route was found)."""
    xy = vertiport_map.xy_m()
    steps = [[0] * len(xy) for _ in xy]
    for i, start in enumerate(xy):
        for j, goal in enumerate(xy):
            if i != j:
                route = shortest_route(
                    start,
                    goal,
                    step_m=step_m,
                    landing_radius_m=landing_radius_m,
                    half_width_m=vertiport_map.area_half_width_m,
                    # Only a pad within 2·radius of j can be nearer than j somewhere in j's disc.
                    rivals_xy=[p for k, p in enumerate(xy) if k != j and math.dist(p, goal) < 2 * landing_radius_m],
                )
                steps[i][j] = None if route is None else len(route)
    return tuple(map(tuple, steps))
