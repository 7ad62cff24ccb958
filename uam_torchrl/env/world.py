"""What a map gives the simulator, as tables: where the pads lie, their passengers' arrival rates
and destinations, and the energy an aircraft needs to leave each pad. ``map_tables`` derives them
for one map; ``CityBank`` for every city of ``EnvConfig.cities``, padded to the most pads and
stacked, so that each environment of a batch can fly its own city (docs/environment.md §2)."""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass

import torch

from uam_torchrl.env.config import CitiesConfig
from uam_torchrl.env.map import VertiportMap, parse_map
from uam_torchrl.env.passengers import gravity_probabilities
from uam_torchrl.env.routes import route_steps

# Where a city with fewer pads than the bank's most keeps the pads it lacks: farther than any
# aircraft can be from a pad of the area, so none is ever the nearest or seen, and no passenger's
# destination (their rates and probabilities are 0). Finite, so distances to it stay numbers.
ABSENT_PAD_M = 1.0e7


@dataclass(frozen=True)
class MapTables:
    """One map's tables, pads in map order."""

    route_steps: tuple  # [i][j]: fewest moves from pad i to a landing on pad j
    nearest_other_pad: list[int]  # per pad, the other pad of fewest moves
    takeoff_min_kwh: torch.Tensor  # (N,) the least energy a take-off from each pad needs (reserve included)
    arrivals_per_h: list[float]  # per pad, with the demand scale
    destination_probs: torch.Tensor  # (N, N) float64, P(destination | origin), gravity model


def map_tables(env, vertiport_map: VertiportMap) -> MapTables:
    """The tables of ``vertiport_map`` under ``env``'s rules (its move length, landing radius, step
    energies, reserve and demand), or a refusal that names the map and the setting to change."""
    cfg, n = env.config, vertiport_map.num_vertiports
    routes = route_steps(vertiport_map, env.step_m, cfg.landing_radius_m)
    unreachable = [
        (vertiport_map.ids[i], vertiport_map.ids[j]) for i in range(n) for j in range(n) if routes[i][j] is None
    ]
    if unreachable:
        raise ValueError(
            f"EnvConfig.landing_radius_m = {cfg.landing_radius_m!r} is not allowed for map {vertiport_map.source}: "
            f"with moves of {env.step_m:.0f} m no route was found for {unreachable[:3]}"
            f"{' and more' if len(unreachable) > 3 else ''}; every vertiport must reach every other, "
            "so use a larger radius"
        )
    # Take off, fly to the nearest other vertiport (fewest moves), land: what leaving a pad needs,
    # and the reserve kept.
    nearest_other_pad = [min((j for j in range(n) if j != i), key=lambda j: routes[i][j]) for i in range(n)]
    takeoff_min_kwh = [2 * env.hover_step_kwh + routes[i][nearest_other_pad[i]] * env.cruise_step_kwh for i in range(n)]
    takeoff_min_kwh = torch.tensor(takeoff_min_kwh, dtype=torch.float32, device=env.device) + env.reserve_kwh
    if cfg.reserve.enabled:  # ... and without being diverted on the way
        xy = vertiport_map.xy_m()
        peaks = [
            env.diversion.undiverted_trip_kwh(xy, i, target, env.half_width_m, 4 * env.num_steps + 100)
            for i, target in enumerate(nearest_other_pad)
        ]
        takeoff_min_kwh = torch.maximum(takeoff_min_kwh, torch.tensor(peaks, device=env.device))

    rates = cfg.demand.arrivals_per_h
    if rates is None:
        rates = [v.arrivals_per_h for v in vertiport_map.vertiports]
    elif len(rates) != n:
        raise ValueError(
            f"EnvConfig.demand.arrivals_per_h = {list(rates)!r} is not allowed: map {vertiport_map.source} has {n} "
            f"vertiports {vertiport_map.ids}, so give {n} rates or None"
        )
    rates = [float(r) * cfg.demand.demand_scale for r in rates]
    probs = gravity_probabilities(vertiport_map.xy_m(), rates, cfg.demand.gravity_exponent)
    return MapTables(routes, nearest_other_pad, takeoff_min_kwh, rates, probs)


def city_draw(seed: int, cities: CitiesConfig) -> tuple[int, float]:
    """(pads, mean arrivals per pad per hour) of city ``seed``: its own draw from the config's
    ranges, apart from the generator's stream, so a city is the same whatever the others are."""
    rng = random.Random(f"uam-cities-{seed}")
    fewest, most = cities.vertiports
    low, high = cities.mean_arrivals_per_h
    return rng.randint(fewest, most), round(rng.uniform(low, high), 2)


@functools.lru_cache(maxsize=4096)
def _generated(num_vertiports: int, seed: int, half_width_m: float, mean_arrivals_per_h: float) -> VertiportMap:
    from uam_torchrl.env.maps import generate_city

    raw = generate_city(num_vertiports, seed, half_width_m=half_width_m, mean_arrivals_per_h=mean_arrivals_per_h)
    return parse_map(raw, source=f"{raw['name']} (generated)")


def city_map(seed: int, cities: CitiesConfig) -> VertiportMap:
    """City ``seed`` of the distribution ``cities`` describes (what ``maps generate`` writes for the
    same pads, seed, area and rate)."""
    num_vertiports, mean_arrivals_per_h = city_draw(seed, cities)
    return _generated(num_vertiports, seed, float(cities.half_width_m), mean_arrivals_per_h)


class CityBank:
    """The tables of cities ``seeds`` under ``env``'s rules, each padded to the most pads M_N of
    any: (M, M_N, ...) tensors on the env's device. Built once per env (about 15 ms a city)."""

    def __init__(self, env, cities: CitiesConfig):
        self.seeds = cities.seeds()
        self.maps = [city_map(seed, cities) for seed in self.seeds]
        tables = [map_tables(env, vertiport_map) for vertiport_map in self.maps]
        count, most = len(self.maps), max(m.num_vertiports for m in self.maps)
        dev = env.device
        self.num_vertiports = most
        self.num_pads = torch.tensor([m.num_vertiports for m in self.maps], device=dev)  # (M,)
        self.present = torch.arange(most, device=dev) < self.num_pads[:, None]  # (M, M_N)
        self.xy_m = torch.full((count, most, 2), ABSENT_PAD_M, device=dev)
        self.takeoff_min_kwh = torch.zeros(count, most, device=dev)
        self.arrivals_per_h = torch.zeros(count, most, device=dev)
        self.destination_cdf = torch.ones(count, most, most, device=dev)
        for k, (vertiport_map, table) in enumerate(zip(self.maps, tables)):
            n = vertiport_map.num_vertiports
            self.xy_m[k, :n] = torch.tensor(vertiport_map.xy_m(), dtype=torch.float32, device=dev)
            self.takeoff_min_kwh[k, :n] = table.takeoff_min_kwh
            self.arrivals_per_h[k, :n] = torch.tensor(table.arrivals_per_h, device=dev)
            cdf = table.destination_probs.cumsum(-1).to(device=dev, dtype=torch.float32)
            cdf[:, n - 1] = 1.0  # the last real pad closes the draw: u < 1 never lands on a pad it lacks
            self.destination_cdf[k, :n, :n] = cdf
        self.routes = [table.route_steps for table in tables]
