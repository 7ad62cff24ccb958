import itertools
import math

import pytest
import torch
from conftest import write_map

from uam_torchrl.env import EnvConfig, UAMEnv, load_map
from uam_torchrl.env.actions import (
    MOVE_ACTIONS,
    NUM_ACTIONS,
    Action,
    move_table_m,
    random_valid_action,
)
from uam_torchrl.env.routes import route_search_limit, shortest_route

STEP_M = 73.762 * 30


def test_action_table():
    assert NUM_ACTIONS == 11
    assert [a.name for a in Action] == [
        "HOLD",
        "EAST",
        "NORTH_EAST",
        "NORTH",
        "NORTH_WEST",
        "WEST",
        "SOUTH_WEST",
        "SOUTH",
        "SOUTH_EAST",
        "TAKE_OFF",
        "LAND",
    ]
    table = move_table_m(STEP_M)
    lengths = table.norm(dim=-1)
    for a in Action:
        expected = STEP_M if a in MOVE_ACTIONS else 0.0
        assert lengths[a].item() == pytest.approx(expected, rel=1e-6)
    assert table[Action.NORTH_EAST].tolist() == pytest.approx([STEP_M / math.sqrt(2)] * 2, rel=1e-6)


@pytest.mark.parametrize("landing_radius_m", [1_600.0, 800.0])
def test_every_vertiport_reaches_every_other_on_the_move_lattice(landing_radius_m):
    m = load_map("dallas")
    table = move_table_m(STEP_M, dtype=torch.float64)
    for i, j in itertools.permutations(range(m.num_vertiports), 2):
        route = shortest_route(
            m.xy_m()[i], m.xy_m()[j], step_m=STEP_M, landing_radius_m=landing_radius_m, half_width_m=m.area_half_width_m
        )
        assert route is not None, (m.ids[i], m.ids[j])
        # Replay the route: inside the area all along, ending within the landing radius.
        x, y = m.xy_m()[i]
        for move in route:
            x, y = x + table[move, 0].item(), y + table[move, 1].item()
            assert abs(x) <= m.area_half_width_m and abs(y) <= m.area_half_width_m
        assert math.hypot(x - m.xy_m()[j][0], y - m.xy_m()[j][1]) <= landing_radius_m
        # Fewest moves: no shorter than the straight line allows.
        assert len(route) >= math.ceil((m.distance_m(i, j) - landing_radius_m) / STEP_M - 1e-9)


def test_route_respects_the_area_boundary():
    # Start near the east edge: the only way west-to-east past it is forbidden, so a detour is not possible.
    assert (
        shortest_route(
            (31_000.0, 0.0),
            (40_000.0, 0.0),
            step_m=STEP_M,
            landing_radius_m=100.0,
            half_width_m=32_000.0,
            max_expansions=2_000,
        )
        is None
    )
    route = shortest_route((0.0, 0.0), (0.0, 10_000.0), step_m=STEP_M, landing_radius_m=1_600.0, half_width_m=32_000.0)
    assert route == [Action.NORTH] * 4


def test_env_rejects_a_landing_radius_that_leaves_a_vertiport_unreachable(tmp_path):
    far = write_map(tmp_path, {"B": 1.0, "E": 1.0}, name="far")
    with pytest.raises(ValueError, match=r"landing_radius_m = 1.0 .*no route was found for \[\('B', 'E'\)"):
        UAMEnv(EnvConfig(map_file=far, landing_radius_m=1.0), seed=0)


def test_random_valid_action_only_picks_valid_actions_uniformly():
    generator = torch.Generator().manual_seed(0)
    mask = torch.zeros(20_000, NUM_ACTIONS, dtype=torch.bool)
    mask[:, [0, 3, 10]] = True
    mask[:5_000] = False
    mask[:5_000, 7] = True
    action = random_valid_action(mask, generator)
    assert mask.gather(-1, action[:, None]).all()
    assert (action[:5_000] == 7).all()
    counts = torch.bincount(action[5_000:], minlength=NUM_ACTIONS)[[0, 3, 10]].float()
    assert (counts / 15_000 - 1 / 3).abs().max() < 0.02


def test_small_steps_are_not_rejected_by_the_route_search_limit():
    # dt_s = 5: moves of 369 m; the longest fewest-moves route (149 moves) needs ~400 000 expansions,
    # twenty times the old fixed limit of 20 000, which refused this valid config.
    env = UAMEnv(EnvConfig(dt_s=5.0, episode_length_s=600.0, landing_radius_m=10_000.0), seed=0)
    steps = [s for i, row in enumerate(env.route_steps) for j, s in enumerate(row) if i != j]
    assert None not in steps and max(steps) == 149 and len(steps) == 20
    assert route_search_limit(env.step_m, 32_000.0) > 400_000
    assert route_search_limit(STEP_M, 32_000.0) == max(20_000, 32 * math.ceil(64_000 / STEP_M) ** 2)
