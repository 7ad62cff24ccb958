"""One evaluation episode as the perfect-information model sees it: the fleet, the legs between pads
with their steps and energies from the simulator's own routes and energy model, and every passenger.

Every number here is the simulator's (``UAMEnv``'s route table, step energies, take-off minimum and
charger power); what the model leaves out is listed in :func:`relaxations` with why leaving it out
can only raise the bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uam_torchrl.env import UAMEnv
from uam_torchrl.env.energy import energy_kwh

# What the model may round in the simulator's favour: the env's own tolerances are 1e-4 kWh (the
# take-off check) and 1e-6 kWh (running empty); the model grants 1e-3 kWh more energy than each.
ENERGY_SLACK_KWH = 1e-3


@dataclass(frozen=True)
class PassengerGroups:
    """Passengers who share an origin, a destination and a boarding window, with their count."""

    origin: np.ndarray  # (G,) pad index
    destination: np.ndarray  # (G,)
    first_step: np.ndarray  # (G,) first state at which they may board: max(arrival step, 0)
    last_step: np.ndarray  # (G,) the last: their deadline
    count: np.ndarray  # (G,)

    @classmethod
    def of(cls, origin, destination, arrival_step, deadline_step) -> "PassengerGroups":
        origin, destination = np.asarray(origin, dtype=np.int64), np.asarray(destination, dtype=np.int64)
        first = np.maximum(np.asarray(arrival_step, dtype=np.int64), 0)
        last = np.asarray(deadline_step, dtype=np.int64)
        if origin.size == 0:
            empty = np.zeros(0, dtype=np.int64)
            return cls(empty, empty, empty, empty, empty)
        keys, count = np.unique(np.stack([origin, destination, first, last], 1), axis=0, return_counts=True)
        return cls(keys[:, 0], keys[:, 1], keys[:, 2], keys[:, 3], count)

    @property
    def total(self) -> int:
        return int(self.count.sum())


@dataclass(frozen=True)
class Instance:
    """The data of one episode's model. Steps are the simulator's: states 0..num_steps, a flight
    i→j departs at state t (TAKE_OFF in step t→t+1) and stands on j at state t + leg_steps[i][j]."""

    num_pads: int
    num_aircraft: int
    num_steps: int
    seats: int
    start_count: np.ndarray  # (N,) aircraft on each pad at state 0
    leg_steps: np.ndarray  # (N, N) TAKE_OFF + fewest moves + LAND; 0 on the diagonal
    leg_kwh: np.ndarray  # (N, N) the energy a flight's steps cost (hover twice, cruise per move)
    flight_deficit_kwh: np.ndarray  # (N, N) what a flight takes from a battery at least (see relaxations)
    takeoff_kwh: np.ndarray  # (N, N) the battery a take-off i→j needs at least
    capacity_kwh: float
    initial_kwh: float
    charge_kwh_per_step: float  # the charger's full power over one step
    chargers: np.ndarray | None  # (N,) aircraft charging at once per pad; None: no limit
    passengers: PassengerGroups

    @property
    def passenger_steps(self) -> np.ndarray:
        """(N, N) the fewest steps a passenger can take from i to j, stops allowed (Floyd–Warshall)."""
        steps = self.leg_steps.astype(float).copy()
        for k in range(self.num_pads):
            steps = np.minimum(steps, steps[:, k : k + 1] + steps[k : k + 1, :])
        return steps.astype(np.int64)


def fleet_energy(env: UAMEnv) -> dict:
    """The legs' steps and energies and the take-off minima of ``env``'s map, rules and aircraft."""
    cfg = env.config
    routes = np.array(env.route_steps, dtype=np.int64)
    n = env.num_vertiports
    leg_steps = np.where(np.eye(n, dtype=bool), 0, routes + 2)
    leg_kwh = 2 * env.hover_step_kwh + routes * env.cruise_step_kwh
    takeoff_min = env.takeoff_min_kwh.cpu().double().numpy() - 1e-4 - ENERGY_SLACK_KWH  # the env's own check
    if cfg.depletion == "lost":
        # A flight that lands has paid its whole cost: it took off with at least that much.
        deficit = leg_kwh - ENERGY_SLACK_KWH
        takeoff = np.maximum(takeoff_min[:, None], deficit)
    else:
        # depletion "none": e = max(e − cost, 0) and the aircraft flies on, so a flight takes at
        # least min(cost, what it took off with) ≥ min(cost, the take-off minimum).
        deficit = np.minimum(leg_kwh, takeoff_min[:, None])
        takeoff = np.broadcast_to(takeoff_min[:, None], (n, n)).copy()
    deficit = np.clip(deficit, 0.0, None)
    np.fill_diagonal(deficit, 0.0)
    return dict(leg_steps=leg_steps, leg_kwh=leg_kwh, flight_deficit_kwh=deficit, takeoff_kwh=takeoff)


def instance_of(env: UAMEnv, start_pads, origin, destination, arrival_step, deadline_step) -> Instance:
    """The model's data for one episode of ``env``: its start pads and its passengers (all of them,
    those a full queue would turn away included)."""
    cfg, n = env.config, env.num_vertiports
    start_pads = np.asarray(start_pads, dtype=np.int64)
    if start_pads.shape != (env.num_agents,) or start_pads.min(initial=0) < 0 or start_pads.max(initial=0) >= n:
        raise ValueError(
            f"start_pads = {start_pads.tolist()} is not allowed; expected {env.num_agents} pad indices in [0, {n})"
        )
    chargers = None
    if env.capacity_on and bool((env.chargers < env.num_agents).any()):
        chargers = env.chargers.cpu().numpy().astype(np.int64)
    return Instance(
        num_pads=n,
        num_aircraft=env.num_agents,
        num_steps=env.num_steps,
        seats=env.num_seats,
        start_count=np.bincount(start_pads, minlength=n),
        capacity_kwh=cfg.battery.capacity_kwh,
        initial_kwh=cfg.battery.capacity_kwh * cfg.battery.initial_soc,
        charge_kwh_per_step=energy_kwh(cfg.battery.charger_power_w, cfg.dt_s),
        chargers=chargers,
        passengers=PassengerGroups.of(origin, destination, arrival_step, deadline_step),
        **fleet_energy(env),
    )


def relaxations(env: UAMEnv) -> list[str]:
    """Each rule of ``env`` the bound's model relaxes, and why that can only raise the bound."""
    cfg = env.config
    items = [
        "Boarding by choice: a passenger boards any aircraft with a free seat at its pad within its "
        "window, and may change aircraft at a stop; the simulator seats the queue first-come first-served "
        "and keeps a passenger on its aircraft. Every simulator boarding is one of the model's choices.",
        "No queue capacity: every drawn passenger waits, also those a full queue turns away "
        f"(demand.queue_capacity = {cfg.demand.queue_capacity}). More passengers can only add deliveries.",
        "Fleet-level counts: aircraft are counted per pad and step, not tracked one by one, with no "
        "separation or collision rule; any simulator schedule gives such counts.",
        "Flights take the fewest steps (TAKE_OFF, the route table's moves, LAND); a longer flight is "
        "represented by the shortest one followed by waiting on the pad, which keeps every passenger "
        "movement and charges where the real aircraft could not.",
        "Energy flows with the fleet, not with each aircraft: the aircraft on one arc share their "
        "batteries (each holds at most a full one, and a take-off needs at least the minimum per aircraft), "
        "so one aircraft's surplus may cover another's need on the same pad and step, and charging never "
        "slows near full (battery.taper_soc relaxed).",
    ]
    if cfg.depletion == "none":
        items.append(
            "depletion = none: an aircraft that empties flies on, so a flight is charged min(its cost, the "
            "take-off minimum) kWh, what it takes at least from a battery that met the take-off check."
        )
    else:
        items.append(
            "depletion = lost: an aircraft lost in the air delivers nothing more; the model lets it stand "
            "on its last pad instead, which can only add deliveries."
        )
    if cfg.airborne_hold:
        items.append("airborne_hold: hovering is represented by waiting on a pad (no stands limit here).")
    if cfg.reserve.enabled:
        items.append(
            "reserve: kept through the take-off minimum (the env's own, reserve included); the diversion "
            "of an aircraft near its reserve is relaxed away (a diverted flight is a flight to the pad it "
            "lands on, charged what any flight there must take)."
        )
    if env.capacity_on:
        items.append(
            "capacity: chargers are kept (charging at a pad at most chargers × full power per step); "
            "FATOs and stands are relaxed away (no limit on take-offs, landings or parked aircraft)."
        )
    return items
