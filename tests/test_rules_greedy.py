"""The greedy dispatcher's rules (uam_torchrl/algorithms/greedy.py), one clause at a time, on hand-made
states of the Dallas map: each state is built so that the clause alone decides the action, beside a
twin state where the clause does not apply and the action changes. The rules greedy_local shares
(they are one ``dispatch``) are checked through both dispatchers.

Energies, with the defaults (150 kWh pack, no reserve, 4 km landing radius, s = 2 213 m a move,
5.31 kWh a hover step, 2.18 kWh a move): the dispatcher's trip estimate for a pad d metres away is
2 · 5.31 + ((d − 4 000) / s · 1.2 + 1) · 2.18 kWh, the 1.2 being ``detour_margin``.
"""

from __future__ import annotations

import pytest
import torch

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.env import GROUP, Action, EnvConfig, UAMEnv
from uam_torchrl.env.config import CapacityConfig, DemandConfig, ReserveConfig
from uam_torchrl.env.observation import pack
from uam_torchrl.env.passengers import EMPTY_SEAT

A, B, C, D, E = range(5)  # DFW Airport, Fort Worth, Downtown Dallas, Love Field, Frisco (map order)
BOTH = ["greedy", "greedy_local"]


def _env(num_agents: int = 1, **rules) -> UAMEnv:
    """No passengers arrive: the queues are only what a state sets."""
    demand = DemandConfig(demand_scale=0.0, initial_queue_s=0.0)
    env = UAMEnv(EnvConfig(num_agents=num_agents, demand=demand, **rules), num_envs=1, seed=0)
    env.reset()
    return env


def _place(env: UAMEnv, k: int, *, pad=None, xy=None, energy_kwh=150.0, to=(), departure_pad=-1) -> None:
    """Aircraft ``k`` on ``pad``, or airborne at ``xy`` (metres), with passengers for the pads ``to``."""
    airborne = pad is None
    where = torch.tensor(xy, dtype=torch.float32) if airborne else env.vertiport_xy[pad]
    altitude = env.config.aircraft.cruise_altitude_m if airborne else 0.0
    env.pad[0, k] = -1 if airborne else pad
    env.position_m[0, k] = torch.cat([where, torch.tensor([altitude])])
    env.energy_kwh[0, k] = energy_kwh
    env.seats[0, k] = torch.tensor(list(to) + [EMPTY_SEAT] * (env.num_seats - len(to)))
    env.departure_pad[0, k] = departure_pad


def _observe(env: UAMEnv, queues: dict[int, int] | None = None):
    """The tensordict the env emits for its current state, with ``queues`` passengers waiting per pad."""
    env.queues.count[0] = torch.tensor([(queues or {}).get(n, 0) for n in range(env.num_vertiports)])
    return pack(env, env._observed(env._restart(torch.zeros(1, dtype=torch.bool))))


def _action(env: UAMEnv, rule: str, queues: dict[int, int] | None = None, k: int = 0) -> int:
    td = _observe(env, queues)
    return int(fixed_policy(rule, env)(td)[GROUP, "action"][0, k])


def _toward(env: UAMEnv, xy, pad: int) -> int:
    """The move whose end lies closest to ``pad`` (this test's own reading of 'fly to the pad')."""
    ends = torch.tensor(xy) + env.move_table[Action.EAST : Action.SOUTH_EAST + 1]
    return int(Action.EAST) + int((ends - env.vertiport_xy[pad]).norm(dim=-1).argmin())


def _xy(env: UAMEnv, pad: int, east_m: float = 0.0, north_m: float = 0.0) -> list[float]:
    return (env.vertiport_xy[pad] + torch.tensor([east_m, north_m])).tolist()


@pytest.mark.parametrize("rule", BOTH)
def test_a_loaded_aircraft_flies_to_the_destination_most_of_its_passengers_share(rule):
    """Over A (just taken off from it), two passengers for Frisco (north-east) and one for Fort
    Worth (south-west): it heads for Frisco; with the majority for Fort Worth, there."""
    env = _env()
    over_a = _xy(env, A)
    assert _toward(env, over_a, E) != _toward(env, over_a, B)
    _place(env, 0, xy=over_a, to=[E, E, B], departure_pad=A)
    assert _action(env, rule) == _toward(env, over_a, E)
    _place(env, 0, xy=over_a, to=[B, B, E], departure_pad=A)
    assert _action(env, rule) == _toward(env, over_a, B)


@pytest.mark.parametrize("rule", BOTH)
def test_within_the_landing_radius_of_its_destination_it_lands_and_not_elsewhere(rule):
    """3 km south of Frisco with passengers mostly for Frisco: LAND; mostly for Love Field (LAND is
    allowed there too): it flies on toward Love Field."""
    env = _env()
    near_e = _xy(env, E, north_m=-3_000.0)
    _place(env, 0, xy=near_e, to=[E, E, D], departure_pad=A)
    assert _observe(env)[GROUP, "action_mask"][0, 0, Action.LAND]
    assert _action(env, rule) == Action.LAND
    _place(env, 0, xy=near_e, to=[D, D, E], departure_pad=A)
    assert _action(env, rule) == _toward(env, near_e, D)


@pytest.mark.parametrize("rule", BOTH)
def test_low_on_energy_in_the_air_it_heads_for_the_nearest_pad(rule):
    """6 km east of A (its nearest pad, to the west) with four passengers for Frisco, 31 km north-east:
    the trip estimate there is about 45 kWh. With 60 kWh it flies on to Frisco; with 30 kWh it turns
    to A. (With no detour margin the estimate would be 13 kWh, and 30 kWh would fly on.)"""
    env = _env()
    east_of_a = _xy(env, A, east_m=6_000.0)
    assert _toward(env, east_of_a, A) != _toward(env, east_of_a, E)
    _place(env, 0, xy=east_of_a, energy_kwh=60.0, to=[E] * 4)
    assert _action(env, rule) == _toward(env, east_of_a, E)
    _place(env, 0, xy=east_of_a, energy_kwh=30.0, to=[E] * 4)
    assert _action(env, rule) == _toward(env, east_of_a, A)


@pytest.mark.parametrize("rule", BOTH)
def test_no_take_off_below_the_trips_energy(rule):
    """A full cabin for Fort Worth on Frisco's pad, 64.6 km away: the trip estimate is 84.4 kWh. At
    80 kWh (above the 75 kWh charging threshold, and above the 41 kWh the env's mask asks for a
    take-off here) it stays and charges; at 88 kWh it leaves. (Without the detour margin, 12.8 kWh.)"""
    env = _env()
    for energy_kwh, expected in ((80.0, Action.HOLD), (88.0, Action.TAKE_OFF)):
        _place(env, 0, pad=E, energy_kwh=energy_kwh, to=[B] * 4)
        assert _observe(env)[GROUP, "action_mask"][0, 0, Action.TAKE_OFF]
        assert _action(env, rule) == expected, energy_kwh


@pytest.mark.parametrize("rule", BOTH)
def test_with_an_energy_reserve_the_trip_keeps_it(rule):
    """The same cabin with a 20 % reserve (30 kWh): the estimate is 114.4 kWh, so at 110 kWh (the
    env's mask asks 83 kWh here) it stays; at 118 kWh it leaves."""
    env = _env(reserve=ReserveConfig(soc=0.2))
    for energy_kwh, expected in ((110.0, Action.HOLD), (118.0, Action.TAKE_OFF)):
        _place(env, 0, pad=E, energy_kwh=energy_kwh, to=[B] * 4)
        assert _observe(env)[GROUP, "action_mask"][0, 0, Action.TAKE_OFF]
        assert _action(env, rule) == expected, energy_kwh


@pytest.mark.parametrize("rule", BOTH)
def test_on_a_pad_it_charges_below_the_threshold_before_leaving(rule):
    """A full cabin for Love Field on Downtown Dallas's pad, 9.4 km away (trip estimate 19 kWh): at
    70 kWh, below soc_threshold = 0.5 of 150 kWh, it holds and charges; at 80 kWh it takes off."""
    env = _env()
    for energy_kwh, expected in ((70.0, Action.HOLD), (80.0, Action.TAKE_OFF)):
        _place(env, 0, pad=C, energy_kwh=energy_kwh, to=[D] * 4)
        assert _observe(env)[GROUP, "action_mask"][0, 0, Action.TAKE_OFF]
        assert _action(env, rule) == expected, energy_kwh


def test_an_empty_aircraft_skips_a_pad_whose_stands_are_all_taken():
    """Greedy with 2 stands a pad: an empty aircraft 6 km north of A, passengers waiting at A (the
    nearer) and at Love Field. With one aircraft parked at A it heads for A; with two (A full, the
    env would refuse the landing) it heads for Love Field instead."""
    env = _env(num_agents=3, capacity=CapacityConfig(stands=2))
    north_of_a = _xy(env, A, north_m=6_000.0)
    waiting = {A: 5, D: 5}
    assert _toward(env, north_of_a, A) != _toward(env, north_of_a, D)
    _place(env, 0, xy=north_of_a)
    _place(env, 1, pad=A)
    _place(env, 2, pad=B)
    assert _action(env, "greedy", waiting) == _toward(env, north_of_a, A)
    _place(env, 2, pad=A)
    assert _action(env, "greedy", waiting) == _toward(env, north_of_a, D)
