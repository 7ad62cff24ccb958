"""The plan of an integer solution, flown in the simulator: aircraft flows split into one schedule of
legs per aircraft, and a policy that flies them step by step under the simulator's own rules.

The simulator decides what the plan delivers: passengers board first-come first-served, a take-off
waits until the battery allows it (and a FATO is free), a diverted aircraft lands where the reserve
sends it. A late aircraft flies its next legs as soon as it can; one that lands elsewhere than planned
flies on from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tensordict.nn import TensorDictModule

from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.env.actions import MOVE_DIRECTIONS, Action
from uam_torchrl.env.energy import charge_step_kwh
from uam_torchrl.env.routes import shortest_route
from uam_torchrl.oracle.instance import Instance


@dataclass(frozen=True)
class Leg:
    departure_step: int  # the state at which it takes off (TAKE_OFF in step t → t + 1)
    origin: int
    destination: int


def aircraft_schedules(
    instance: Instance, flights: np.ndarray, flight_counts: np.ndarray, wait_counts: np.ndarray, start_pads, env: UAMEnv
) -> list[list[Leg]]:
    """Split integer fleet flows into a list of legs per aircraft (agent order, from ``start_pads``).
    Among the aircraft on a pad, the fullest batteries (as the simulator would charge and spend them)
    take the most expensive flights."""
    n, horizon = instance.num_pads, instance.num_steps
    by_departure: dict[tuple[int, int], list[int]] = {}
    for (i, j, t), count in zip(flights.tolist(), flight_counts.tolist()):
        by_departure.setdefault((i, t), []).extend([j] * int(count))
    energy_kwh = [instance.initial_kwh] * instance.num_aircraft
    at: dict[tuple[int, int], list[int]] = {}
    for agent, pad in enumerate(start_pads):
        at.setdefault((int(pad), 0), []).append(agent)
    schedules: list[list[Leg]] = [[] for _ in range(instance.num_aircraft)]
    battery, dt_s = env.config.battery, env.config.dt_s
    for t in range(horizon):
        for p in range(n):
            here = at.pop((p, t), [])
            if not here:
                continue
            destinations = sorted(by_departure.get((p, t), []), key=lambda j: -instance.leg_kwh[p, j])
            if len(destinations) + int(wait_counts[p, t]) != len(here):
                raise ValueError(f"the fleet flows do not conserve aircraft at pad {p}, state {t}")
            here.sort(key=lambda agent: -energy_kwh[agent])
            for agent, j in zip(here, destinations):
                schedules[agent].append(Leg(t, p, j))
                cost = instance.leg_kwh[p, j]
                energy_kwh[agent] = energy_kwh[agent] - cost
                if env.config.depletion == "none":
                    energy_kwh[agent] = max(energy_kwh[agent], 0.0)
                at.setdefault((j, t + int(instance.leg_steps[p, j])), []).append(agent)
            for agent in here[len(destinations) :]:
                now = torch.tensor([energy_kwh[agent]])
                energy_kwh[agent] = float(now + charge_step_kwh(now, battery, dt_s))
                at.setdefault((p, t + 1), []).append(agent)
    return schedules


class _Routes:
    """The moves from a point to where LAND lands on a pad, as route_steps finds them (cached)."""

    def __init__(self, env: UAMEnv):
        self.xy = env.vertiport_map.xy_m()
        self.step_m, self.radius_m = env.step_m, env.config.landing_radius_m
        self.half_width_m = env.vertiport_map.area_half_width_m
        self._cache: dict[tuple, list[Action]] = {}

    def moves(self, start_xy: tuple[float, float], goal: int) -> list[Action]:
        key = (round(start_xy[0], 1), round(start_xy[1], 1), goal)
        if key not in self._cache:
            goal_xy = self.xy[goal]
            rivals = [p for k, p in enumerate(self.xy) if k != goal and math.dist(p, goal_xy) < 2 * self.radius_m]
            route = shortest_route(
                start_xy,
                goal_xy,
                step_m=self.step_m,
                landing_radius_m=self.radius_m,
                half_width_m=self.half_width_m,
                rivals_xy=rivals,
            )
            self._cache[key] = route or []
        return self._cache[key]


class _Pilot:
    """One aircraft flying its legs: where it is in them, and the moves left of the current one."""

    def __init__(self, legs: list[Leg]):
        self.legs = list(legs)
        self.next_leg = 0
        self.flying_to: int | None = None
        self.moves: list[Action] = []
        self.expected_xy: tuple[float, float] | None = None

    def act(self, t: int, xy: tuple[float, float], airborne: bool, pad: int, mask: list[bool], routes: _Routes) -> int:
        if not airborne:
            self.flying_to = None
            while self.next_leg < len(self.legs) and self.legs[self.next_leg].destination == pad:
                self.next_leg += 1  # already there (it landed elsewhere than planned before)
            if self.next_leg >= len(self.legs) or t < self.legs[self.next_leg].departure_step:
                return int(Action.HOLD)
            return int(Action.TAKE_OFF) if mask[Action.TAKE_OFF] else int(Action.HOLD)
        if self.flying_to is None:  # took off last step
            self.flying_to = self.legs[self.next_leg].destination
            self.next_leg += 1
            self.moves = list(routes.moves(xy, self.flying_to))
            self.expected_xy = xy
        if self.expected_xy is not None and math.dist(xy, self.expected_xy) > 1.0:
            self.moves = list(routes.moves(xy, self.flying_to))  # sent off the route: find it again
        if not self.moves:
            self.expected_xy = xy
            return int(Action.LAND) if mask[Action.LAND] else int(Action.HOLD)
        move = self.moves[0]
        if not mask[move]:
            self.expected_xy = xy
            return int(Action.HOLD)
        self.moves.pop(0)
        dx, dy = MOVE_DIRECTIONS[int(move) - int(Action.EAST)]
        self.expected_xy = (xy[0] + routes.step_m * dx, xy[1] + routes.step_m * dy)
        return int(move)


@dataclass(frozen=True)
class EpisodePlan:
    """One episode's schedules, and the pads its aircraft start from (what the plan was made for)."""

    start_pads: tuple[int, ...]
    schedules: list[list[Leg]]  # per aircraft, agent order


class PlanPolicy(torch.nn.Module):
    """Flies every episode's plan: ``plans[k]`` for evaluation episode k, which is environment
    k % num_envs of round k // num_envs. It reads the state's clock, each aircraft's position and its
    action mask, and counts rounds by the clock's returns to 0. ``plans`` may be a function that makes
    them, called on first use (building the policy, as run.py's checks do, solves nothing)."""

    def __init__(self, env: UAMEnv, plans: list[EpisodePlan] | Callable[[], list[EpisodePlan]], num_envs: int):
        super().__init__()
        self.routes = _Routes(env)
        self._plans, self.num_envs, self.num_steps = plans, num_envs, env.num_steps
        self.num_agents = env.num_agents
        self.vertiport_xy = env.vertiport_xy.cpu()
        self.time_left = env.state_layout["time_left"]
        self.round, self.last_t, self.pilots = -1, None, []

    @property
    def plans(self) -> list[EpisodePlan]:
        if callable(self._plans):
            self._plans = self._plans()
        return self._plans

    def _start_round(self, start_pads: list[list[int]]) -> None:
        self.round += 1
        self.pilots = []
        for b, pads in enumerate(start_pads):
            episode = self.round * self.num_envs + b
            if episode >= len(self.plans):  # an environment past the last episode (a last round not full)
                self.pilots.append([_Pilot([]) for _ in range(self.num_agents)])
                continue
            plan = self.plans[episode]
            if tuple(pads) != plan.start_pads:
                raise RuntimeError(
                    f"the plan of evaluation episode {episode} starts its aircraft on pads {list(plan.start_pads)}, "
                    f"but this episode starts them on {pads}: it was planned for another evaluation (its "
                    "eval.seed, eval.episodes and eval.num_envs must be those it plays)"
                )
            self.pilots.append([_Pilot(agent_legs) for agent_legs in plan.schedules])

    def forward(self, state: torch.Tensor, position_m: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        t = int(round((1.0 - float(state[0, self.time_left][0])) * self.num_steps))
        position, allowed = position_m.cpu(), mask.cpu().tolist()
        nearest = (position[..., None, :2] - self.vertiport_xy).norm(dim=-1).argmin(-1).tolist()
        if t == 0 and self.last_t != 0:
            self._start_round(nearest)
        self.last_t = t
        airborne = (position[..., 2] > 0).tolist()
        xy = position[..., :2].tolist()
        actions = [
            [
                pilot.act(t, tuple(xy[b][a]), airborne[b][a], nearest[b][a], allowed[b][a], self.routes)
                for a, pilot in enumerate(self.pilots[b])
            ]
            for b in range(len(self.pilots))
        ]
        return torch.tensor(actions, dtype=torch.long, device=mask.device)


def plan_policy(
    env: UAMEnv, plans: list[EpisodePlan] | Callable[[], list[EpisodePlan]], num_envs: int
) -> TensorDictModule:
    return TensorDictModule(
        PlanPolicy(env, plans, num_envs),
        in_keys=["state", (GROUP, "info", "position_m"), (GROUP, "action_mask")],
        out_keys=[env.action_key],
    )
