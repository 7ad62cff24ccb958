"""The landing radius against the map and the move (docs/environment.md §4): a radius wider than the
area and a move longer than a landing disc is wide are refused with the bound and why; discs of two
pads may overlap, and then a route ends where LAND, which takes the nearest pad, lands on its
destination, as the simulator itself requires; each refusal names the key as the user typed it."""

from __future__ import annotations

import math

import pytest
import torch
import yaml

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import Action
from uam_torchrl.env.map import EARTH_RADIUS_M


def test_a_radius_wider_than_the_area_is_refused_with_its_bound():
    with pytest.raises(ValueError) as refused:
        UAMEnv(EnvConfig(landing_radius_m=1e9), num_envs=1)
    assert str(refused.value).startswith("EnvConfig.landing_radius_m = 1000000000.0 is not allowed for map ")
    assert str(refused.value).endswith(
        "it exceeds the area's half-width of 32000 m, so it no longer limits where an aircraft may land; expected "
        "at most 32000 m"
    )
    UAMEnv(EnvConfig(landing_radius_m=32_000.0), num_envs=1)  # the bound itself is allowed


def test_a_move_longer_than_a_landing_disc_is_wide_is_refused():
    """dt_s = 120 s: moves of 73.762 × 120 = 8 851 m, wider than the 8 000 m of a 4 km disc."""
    with pytest.raises(ValueError, match=r"landing_radius_m = 4000.0 is not allowed with moves of 8851 m .*"):
        UAMEnv(EnvConfig(dt_s=120.0), num_envs=1)
    with pytest.raises(ValueError, match=r"expected landing_radius_m >= 4426 m or a shorter dt_s"):
        UAMEnv(EnvConfig(dt_s=120.0), num_envs=1)
    UAMEnv(EnvConfig(dt_s=120.0, landing_radius_m=4_426.0), num_envs=1)
    UAMEnv(EnvConfig(dt_s=100.0), num_envs=1)  # moves of 7 376 m: within the disc's width


def _two_close_pads(tmp_path, apart_m: float = 3_000.0) -> str:
    """Pad A and pad B ``apart_m`` east of it (their 4 km discs overlap), and C far to the north."""
    lat, lon = 32.90, -97.00
    east_deg = math.degrees(apart_m / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    north_deg = math.degrees(20_000.0 / EARTH_RADIUS_M)
    sites = [
        {"id": "A", "name": "A", "latitude": lat, "longitude": lon, "arrivals_per_h": 10.0},
        {"id": "B", "name": "B", "latitude": lat, "longitude": lon + east_deg, "arrivals_per_h": 10.0},
        {"id": "C", "name": "C", "latitude": lat + north_deg, "longitude": lon, "arrivals_per_h": 10.0},
    ]
    path = tmp_path / "close.yaml"
    path.write_text(yaml.safe_dump({"name": "close", "area_half_width_m": 32_000.0, "vertiports": sites}))
    return str(path)


def test_with_overlapping_discs_a_route_ends_where_land_takes_its_destination(tmp_path):
    """Pads 3 km apart: just after take-off from A the aircraft is within B's radius, yet LAND would
    take A, its nearest (its departure pad, masked). The route A→B is one move, as the simulator
    requires, not the zero moves "within the radius of B" counted; the take-off minimum holds it."""
    env = UAMEnv(
        EnvConfig(map_file=_two_close_pads(tmp_path), num_agents=2, initial_pads="round_robin"), num_envs=1, seed=0
    )
    a, b = 0, 1
    assert 2_900 < env.vertiport_map.distance_m(a, b) < 3_100
    assert env.route_steps[a][b] == 1 and env.route_steps[b][a] == 1
    one_move_kwh = 2 * env.hover_step_kwh + env.cruise_step_kwh
    assert env.takeoff_min_kwh[a].item() == pytest.approx(one_move_kwh)

    td = env.reset()
    assert env.pad[0].tolist() == [a, b]

    def step(action: Action):
        nonlocal td
        td["agents", "action"] = torch.tensor([[int(action), int(Action.HOLD)]])
        td = env.step(td)["next"]
        return td["agents", "action_mask"][0, 0]

    mask = step(Action.TAKE_OFF)
    assert not mask[Action.LAND]  # over A, within B's radius: LAND would take A, the departure pad
    mask = step(Action.EAST)  # the one move of the route: B is now the nearest pad
    assert mask[Action.LAND]
    step(Action.LAND)
    assert env.pad[0, 0].item() == b


def test_on_a_map_whose_discs_do_not_overlap_every_route_is_as_before():
    """Dallas at 4 km (its closest pads 9.35 km apart): within a pad's radius that pad is the nearest,
    so the destination condition changes no route (the lattice's own counts, tests/test_actions.py)."""
    from uam_torchrl.env.map import load_map
    from uam_torchrl.env.routes import shortest_route

    env = UAMEnv(EnvConfig(), num_envs=1)
    xy = load_map("dallas").xy_m()
    for i, start in enumerate(xy):
        for j, goal in enumerate(xy):
            if i != j:
                route = shortest_route(start, goal, step_m=env.step_m, landing_radius_m=4_000.0, half_width_m=32_000.0)
                assert env.route_steps[i][j] == len(route)


def test_the_pettingzoo_constructor_names_its_own_argument():
    from uam_torchrl.pettingzoo import parallel_env

    with pytest.raises(ValueError, match=r"^config.reserve.soc = 1.5 is not allowed; expected a share in \[0, 1\)$"):
        parallel_env(config={"reserve": {"soc": 1.5}})
    with pytest.raises(ValueError, match=r"^config.landing_radius_m = 1000000000.0 is not allowed for map "):
        parallel_env(config={"landing_radius_m": 1e9})
    with pytest.raises(ValueError, match=r"^config.landing_radus_m is not allowed: Key 'landing_radus_m' not in"):
        parallel_env(config={"landing_radus_m": 1.0})
    with pytest.raises(ValueError, match=r"^config = 5 is not allowed; expected an EnvConfig, a dict of its settings"):
        parallel_env(config=5)
    assert parallel_env(config={"num_agents": 3}).simulator.num_agents == 3


def test_evaluate_names_an_override_as_typed(finished_run, tmp_path):
    from uam_torchrl.evaluate import prepare_evaluation

    with pytest.raises(ValueError, match=r"^env.reserve.soc = 1.5 is not allowed"):
        prepare_evaluation(finished_run, ["env.reserve.soc=1.5"], tmp_path / "out")
    with pytest.raises(ValueError, match=r"^env.landing_radius_m = 1000000000.0 is not allowed for map "):
        prepare_evaluation(finished_run, ["env.landing_radius_m=1e9"], tmp_path / "out")
