"""The egocentric observation (env.observation.frame=egocentric, issue #47 item 1): its layout, its
entries against the state, its invariance to relabelling the pads and the aircraft, the checker's
view of it, and greedy_local reading it."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

from uam_torchrl.algorithms.greedy import EgocentricGreedyDispatcher, LocalGreedyDispatcher
from uam_torchrl.env import UAMEnv, observation
from uam_torchrl.env.config import EnvConfig, ObservationConfig
from uam_torchrl.env.invariants import InvariantChecker
from uam_torchrl.env.maps import generate_city, write_map
from uam_torchrl.env.passengers import EMPTY_SEAT


def egocentric(k_aircraft=3, k_pads=4, queues=True, **env) -> EnvConfig:
    seen = ObservationConfig(
        frame="egocentric", nearest_aircraft=k_aircraft, nearest_vertiports=k_pads, vertiport_queues=queues
    )
    return EnvConfig(observation=seen, **env)


def current_observation(env: UAMEnv) -> torch.Tensor:
    return observation.agent_observation(env, env._geometry(), observation.shared_features(env))


def random_rollout(env: UAMEnv, steps: int, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    for _ in range(steps):
        probs = td["agents", "action_mask"].float()
        td["agents", "action"] = torch.multinomial(probs.flatten(0, 1), 1, generator=generator).view(probs.shape[:2])
        td = env.step(td)["next"]
    return td


@pytest.fixture(scope="module")
def cities(tmp_path_factory):
    """A generated 6-pad city and the same city with its pads listed in another order."""
    folder = tmp_path_factory.mktemp("cities")
    raw = generate_city(6, seed=3, half_width_m=20_000.0, mean_arrivals_per_h=30.0)
    order = [4, 2, 0, 5, 1, 3]
    relabelled = copy.deepcopy(raw)
    relabelled["vertiports"] = [raw["vertiports"][i] for i in order]
    return (
        write_map(raw, folder / "city.yaml", command="test"),
        write_map(relabelled, folder / "relabelled.yaml", command="test"),
        order,
    )


def test_the_size_depends_on_neither_the_fleet_nor_the_map(cities):
    sizes = {
        UAMEnv(egocentric(num_agents=j, map_file=str(m)), num_envs=1, seed=0).obs_layout.size
        for j in (1, 4, 10)
        for m in ("dallas", cities[0])
    }
    assert sizes == {4 + 4 * 2 + 4 + 4 + 4 + 4 * 2 + 4 + 3 * 3 + 3}
    env = UAMEnv(egocentric(queues=False), num_envs=2, seed=0)
    names = [f.name for f in env.obs_layout.fields]
    assert "vertiport_queue" not in names and "seat_destination" not in names and "position" not in names
    assert env.observation_spec["agents", "observation"].shape == (2, 10, env.obs_layout.size)
    assert UAMEnv(num_envs=1).obs_layout.size == 41  # the paper's layout stays the default


def test_egocentric_needs_both_k_and_a_known_frame():
    with pytest.raises(ValueError, match=r"frame = 'egocentric' is not allowed with nearest_aircraft = None"):
        EnvConfig(observation=ObservationConfig(frame="egocentric", nearest_vertiports=3)).validate()
    with pytest.raises(ValueError, match=r"frame = 'polar' is not allowed; expected one of \('map', 'egocentric'\)"):
        EnvConfig(observation=ObservationConfig(frame="polar")).validate()


def test_the_entries_are_the_state_seen_from_the_aircraft():
    env = UAMEnv(egocentric(num_agents=3, k_pads=7), num_envs=1, seed=0)
    env.reset()
    unit_m = env.config.observation_range_m
    # Aircraft 0 airborne at (1 km, -2 km) with two passengers for pad 2 and one for pad 4; 1 km east
    # of it aircraft 1, and aircraft 2 on pad 0.
    env.pad = torch.tensor([[-1, -1, 0]])
    env.position_m = torch.tensor([[[1000.0, -2000.0, 600.0], [2000.0, -2000.0, 600.0], [0.0, 0.0, 0.0]]])
    env.position_m[0, 2, :2] = env.vertiport_xy[0]
    env.seats = torch.full_like(env.seats, EMPTY_SEAT)
    env.seats[0, 0, :3] = torch.tensor([2, 4, 2])
    obs, layout = current_observation(env)[0, 0], env.obs_layout
    xy = env.position_m[0, 0, :2]
    pad_m = torch.linalg.vector_norm(torch.nn.functional.pad(env.vertiport_xy - xy, (0, 1), value=-600.0), dim=-1)
    order = pad_m.argsort()
    offsets = obs[layout["vertiport_offset"]].view(7, 2)
    torch.testing.assert_close(offsets[:5], (env.vertiport_xy[order] - xy) / unit_m)
    assert (offsets[5:] == 0).all() and (obs[layout["vertiport_distance"]][5:] == -1).all()
    torch.testing.assert_close(obs[layout["vertiport_distance"]][:5], pad_m[order] / unit_m)
    torch.testing.assert_close(obs[layout["vertiport_rate"]][:5], env.arrivals_per_min[order])
    destination = obs[layout["destination_offset"]].view(4, 2)
    torch.testing.assert_close(destination[:3], (env.vertiport_xy[[2, 4, 2]] - xy) / unit_m)
    assert (destination[3] == 0).all() and obs[layout["destination_distance"]][3] == -1
    aircraft = obs[layout["aircraft_offset"]].view(3, 3)
    torch.testing.assert_close(aircraft[0], torch.tensor([1000.0, 0.0, 0.0]) / unit_m)
    assert obs[layout["airborne"]] == 1 and obs[layout["pad_queue"]] == 0
    assert observation.seats_taken(env, current_observation(env))[0].tolist() == [3, 0, 0]


@pytest.mark.parametrize("obs_mode", ["pomdp", "fomdp"])
def test_relabelling_the_pads_and_the_aircraft_changes_no_agent_s_view(cities, obs_mode):
    """The same situation on the same city, its pads listed in another order and its aircraft
    numbered another way: every agent sees exactly what it saw (the map-order layout does not)."""
    city, relabelled, order = cities
    base = UAMEnv(egocentric(num_agents=5, k_pads=8, obs_mode=obs_mode, map_file=str(city)), num_envs=3, seed=1)
    other = UAMEnv(egocentric(num_agents=5, k_pads=8, obs_mode=obs_mode, map_file=str(relabelled)), num_envs=3, seed=1)
    random_rollout(base, 40)
    other.reset()
    new_index = torch.tensor(order).argsort()  # pad i of the city is pad new_index[i] of the relabelled one
    agents = torch.tensor([3, 0, 4, 1, 2])  # agent a of `other` is agent agents[a] of `base`
    other.position_m = base.position_m[:, agents].clone()
    other.energy_kwh = base.energy_kwh[:, agents].clone()
    other.pad = torch.where(base.pad >= 0, new_index[base.pad.clamp_min(0)], -1)[:, agents]
    other.seats = torch.where(base.seats >= 0, new_index[base.seats.clamp_min(0)], EMPTY_SEAT)[:, agents]
    other.lost, other.t = base.lost[:, agents].clone(), base.t.clone()
    other.queues.count = base.queues.count[:, order].clone()
    assert (other.vertiport_xy == base.vertiport_xy[order]).all()
    seen, seen_relabelled = current_observation(base), current_observation(other)
    assert (base.seats >= 0).any() and (base.pad < 0).any() and (base.queues.count > 0).any()
    torch.testing.assert_close(seen_relabelled, seen[:, agents], atol=1e-6, rtol=0)
    assert EgocentricGreedyDispatcher(other)(seen_relabelled, torch.ones(3, 5, 11, dtype=torch.bool)).equal(
        EgocentricGreedyDispatcher(base)(seen, torch.ones(3, 5, 11, dtype=torch.bool))[:, agents]
    )
    # The paper's layout names pads by index: the same relabelling changes what agents see.
    paper = UAMEnv(EnvConfig(num_agents=5, map_file=str(city)), num_envs=1, seed=1)
    paper_relabelled = UAMEnv(EnvConfig(num_agents=5, map_file=str(relabelled)), num_envs=1, seed=1)
    for env in (paper, paper_relabelled):
        env.reset()
        env.pad, env.position_m = torch.full_like(env.pad, -1), torch.tensor([[[0.0, 0.0, 600.0]] * 5])
    assert not torch.equal(current_observation(paper), current_observation(paper_relabelled))


@pytest.mark.parametrize("obs_mode", ["pomdp", "fomdp"])
def test_the_checker_holds_on_random_and_greedy_steps_and_catches_a_wrong_entry(obs_mode):
    env = UAMEnv(egocentric(num_agents=6, k_pads=7, obs_mode=obs_mode), num_envs=6, seed=2)
    checker, rule = InvariantChecker(env), EgocentricGreedyDispatcher(env)
    generator = torch.Generator().manual_seed(0)
    td, failed = env.reset(), set()
    for step in range(60):
        mask = td["agents", "action_mask"]
        if step % 2:
            td["agents", "action"] = rule(td["agents", "observation"], mask)
        else:
            td["agents", "action"] = torch.multinomial(mask.flatten(0, 1).float(), 1, generator=generator).view(6, 6)
        out = env.step(td)
        failed |= set(checker.transition(td, out["next"]))
        td = out["next"]
    assert failed == set()
    layout = env.obs_layout
    for field, expected in (
        ("vertiport_distance", "vertiport_distance: the k nearest pads"),
        ("aircraft_offset", "aircraft_offset: each aircraft's offset"),
        ("vertiport_queue", "vertiport_queue: a true queue"),
        ("destination_offset", "destination_offset: each seat's destination"),
    ):
        broken = td.clone()
        broken["agents", "observation"][0, 0, layout[field].start] += 0.25
        assert any(name.startswith(expected) for name in checker.observation(broken)), field


def test_greedy_local_reads_it_and_serves_as_on_the_map_layout():
    """The like-for-like rule on the egocentric observation: the same rules (a tie between
    destinations goes to the nearest, not to the lower pad index), so about the same services."""

    def served(config, rule):
        env = UAMEnv(config, num_envs=16, seed=2023)
        policy, td = rule(env), env.reset()
        for _ in range(env.num_steps):
            td["agents", "action"] = policy(td["agents", "observation"], td["agents", "action_mask"])
            td = env.step(td)["next"]
        return td["info", "passengers_served"].mean().item()

    paper = served(EnvConfig(observation=ObservationConfig(vertiport_queues=True)), LocalGreedyDispatcher)
    own_frame = served(egocentric(k_pads=5, queues=True), EgocentricGreedyDispatcher)
    assert 0.95 * paper <= own_frame <= 1.05 * paper, (paper, own_frame)


def test_the_documented_table_is_the_layout():
    from uam_torchrl.env.layout import egocentric_layout

    text = (Path(__file__).resolve().parents[1] / "docs" / "environment.md").read_text()
    section = text.split("### The egocentric observation", 1)[1].split("Choices, and why", 1)[0]
    rows = [tuple(cell.strip() for cell in line.strip("|").split("|")) for line in section.splitlines()]
    documented = [row for row in rows if len(row) == 3 and row[0][:1].isdigit()]
    layout = egocentric_layout(4, nearest_aircraft=4, nearest_vertiports=5, vertiport_queues=True)
    assert documented == layout.table() and layout.size == 57


def test_the_rule_teaches_and_guides_on_the_egocentric_frame_and_not_on_k_nearest_distances():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    conf = str(Path(__file__).resolve().parents[1] / "conf")
    nearest = ["env.observation.nearest_aircraft=3", "env.observation.nearest_vertiports=5"]
    with initialize_config_dir(config_dir=conf, version_base=None):
        own_frame = compose(
            "config", overrides=["algo=commnet_mappo_imitation", "env.observation.frame=egocentric", *nearest]
        )
        to_run_config(own_frame).validate()
        with pytest.raises(
            ValueError, match=r"train.imitate = 'greedy_local' is not allowed .* or env.observation.frame"
        ):
            to_run_config(compose("config", overrides=["algo=commnet_mappo_imitation", *nearest])).validate()
