"""Per-environment maps (env.cities, issue #47 item 2): each environment of a batch flies its own
generated city; one city steps exactly as a one-map env of that city does; the held-out cities are
never drawn in training; the pads a smaller city lacks are never used."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import step_mdp

from uam_torchrl.algorithms.greedy import EgocentricGreedyDispatcher
from uam_torchrl.env import UAMEnv
from uam_torchrl.env.config import CitiesConfig, EnvConfig, ObservationConfig, ReserveConfig
from uam_torchrl.env.invariants import InvariantChecker
from uam_torchrl.env.maps import write_map
from uam_torchrl.env.world import city_draw, city_map

EGOCENTRIC = ObservationConfig(frame="egocentric", nearest_aircraft=3, nearest_vertiports=6, vertiport_queues=True)


def cities_config(**cities) -> EnvConfig:
    return EnvConfig(observation=EGOCENTRIC, cities=CitiesConfig(enabled=True, **cities))


def random_steps(env: UAMEnv, steps: int, seed: int = 0, rule=None, check=None):
    """Every output of ``steps`` steps (random valid actions, or ``rule`` every other step) through
    automatic resets; ``check(before, after)`` sees each transition."""
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    outputs = [td.clone()]
    for step in range(steps):
        mask = td["agents", "action_mask"]
        if rule is not None and step % 2:
            action = rule(td["agents", "observation"], mask)
        else:
            action = torch.multinomial(mask.flatten(0, 1).float(), 1, generator=generator).view(mask.shape[:2])
        td["agents", "action"] = action
        out = env.step(td)
        if check is not None:  # before the reset: the checker reads the env's state beside the output
            check(td, out["next"])
        outputs.append(out.clone())
        td = step_mdp(out)
        if bool(td["done"].any()):
            td.set("_reset", td["done"].clone())
            td = env.reset(td)
    return outputs


@pytest.mark.parametrize(
    "rules", [{}, {"reserve": ReserveConfig(soc=0.2), "obs_mode": "fomdp"}], ids=["default", "reserve"]
)
def test_one_city_steps_exactly_as_a_one_map_env_of_that_city(tmp_path, rules):
    """The per-environment path (gathers from a bank) against the one-map path (the map's own
    tables): the same seed and actions give the same bits, over two episodes with their resets."""
    seed = 1_000_003
    config = cities_config(eval_seeds=[seed, seed + 1], split="eval")
    config = EnvConfig(**{**config.__dict__, **rules})
    num_pads, rate = city_draw(seed, config.cities)
    path = tmp_path / "city.yaml"
    from uam_torchrl.env.maps import generate_city

    write_map(generate_city(num_pads, seed, half_width_m=32_000.0, mean_arrivals_per_h=rate), path, command="test")
    one_map = EnvConfig(**{**config.__dict__, "cities": CitiesConfig(), "map_file": str(path)})
    banked, single = UAMEnv(config, num_envs=4, seed=7), UAMEnv(one_map, num_envs=4, seed=7)
    assert banked.cities is not None and single.cities is None
    assert torch.equal(banked.vertiport_xy[0], single.vertiport_xy)
    assert torch.equal(banked.takeoff_min_kwh[0], single.takeoff_min_kwh)
    one_map_state = single.state_layout.size  # the per-environment state appends where the pads lie
    pads = torch.cat([single.vertiport_xy.flatten() / single.half_width_m, torch.ones(single.num_vertiports)])
    for t, (a, b) in enumerate(zip(random_steps(banked, 250), random_steps(single, 250))):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            if key in ("state", ("next", "state")):
                assert torch.equal(a.get(key)[..., :one_map_state], b.get(key)), f"step {t}: {key} differs"
                assert torch.equal(a.get(key)[..., one_map_state:], pads.expand(4, -1)), f"step {t}: {key}'s pads"
            else:
                assert torch.equal(a.get(key), b.get(key)), f"step {t}: {key} differs"


def test_cities_are_drawn_per_environment_and_the_held_out_ones_never_in_training():
    env = UAMEnv(cities_config(train_seeds=[0, 30], eval_seeds=[500, 505]), num_envs=16, seed=0)
    drawn = set()
    for _ in range(20):
        env.reset()
        drawn |= set(env.city.tolist())
        assert (env.num_pads == env.cities.num_pads[env.city]).all()
        assert (env.pad < env.num_pads[:, None]).all()  # every aircraft starts on a pad of its city
    assert len(drawn) > 20 and all(env.cities.seeds[c] in range(0, 30) for c in drawn)
    assert len(set(env.num_pads.tolist())) > 1  # cities of different sizes side by side
    held_out = UAMEnv(cities_config(train_seeds=[0, 30], eval_seeds=[500, 505]).evaluated(), num_envs=3, seed=0)
    turns = []
    for _ in range(3):
        held_out.reset()
        turns.append([held_out.cities.seeds[c] for c in held_out.city.tolist()])
    assert turns == [[500, 501, 502], [503, 504, 500], [501, 502, 503]]  # env b's r-th episode: (b + 3r) mod 5
    assert held_out.map_of(0).name == f"city_n{city_draw(501, held_out.config.cities)[0]}_seed501"
    with pytest.raises(ValueError, match=r"eval_seeds = \[20, 40\] is not allowed: it overlaps train_seeds"):
        cities_config(train_seeds=[0, 30], eval_seeds=[20, 40])


def test_a_city_s_missing_pads_are_never_flown_to_nor_asked_for_and_every_invariant_holds():
    env = UAMEnv(cities_config(train_seeds=[0, 40], vertiports=[3, 9]), num_envs=12, seed=4)
    checker, failed = InvariantChecker(env), set()
    lacking = []

    def check(before, after):
        failed.update(checker.transition(before, after))
        absent = ~env.pad_present
        lacking.append(int(absent.sum()))
        assert (env.queues.count * absent).sum() == 0  # nobody waits at a pad the city lacks
        assert ((env.seats >= env.num_pads[:, None, None]) & (env.seats >= 0)).sum() == 0  # nor is bound there
        assert (env.pad < env.num_pads[:, None]).all()  # no aircraft lands there
        assert (env.vertiport_counters["stand_occupancy"] * absent).sum() == 0

    random_steps(env, 300, rule=EgocentricGreedyDispatcher(env), check=check)
    assert failed == set() and max(lacking) > 0


def test_cities_refuse_what_they_do_not_carry():
    with pytest.raises(ValueError, match=r"cities.enabled = true is not allowed with observation.frame = 'map'"):
        EnvConfig(cities=CitiesConfig(enabled=True))
    with pytest.raises(ValueError, match=r"not allowed with capacity = .*'stands': 4"):
        EnvConfig(observation=EGOCENTRIC, cities=CitiesConfig(enabled=True), capacity={"stands": 4})
    with pytest.raises(ValueError, match=r"not allowed with demand.arrivals_per_h = \[1.0, 2.0\]"):
        EnvConfig(observation=EGOCENTRIC, cities=CitiesConfig(enabled=True), demand={"arrivals_per_h": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"cities.vertiports = \[5, 3\] is not allowed"):
        cities_config(vertiports=[5, 3])
    with pytest.raises(ValueError, match=r"cities.split = 'test' is not allowed; expected one of \('train', 'eval'\)"):
        cities_config(split="test")


def test_a_city_is_the_generator_s_map_of_its_seed():
    cities = CitiesConfig(enabled=True)
    num_pads, rate = city_draw(12, cities)
    assert cities.vertiports[0] <= num_pads <= cities.vertiports[1] and 10.0 <= rate <= 30.0
    assert city_draw(12, cities) == (num_pads, rate) and city_draw(13, cities) != (num_pads, rate)
    vertiport_map = city_map(12, cities)
    assert vertiport_map.num_vertiports == num_pads and vertiport_map.area_half_width_m == 32_000.0


def test_the_pettingzoo_adapter_and_its_checkers_take_cities():
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test
    from pettingzoo.utils.conversions import parallel_to_aec

    from uam_torchrl.pettingzoo import parallel_env

    short = cities_config(train_seeds=[0, 20])
    short = EnvConfig(**{**short.__dict__, "episode_length_s": 600.0})
    parallel_api_test(parallel_env(short), num_cycles=60)
    api_test(parallel_to_aec(parallel_env(short)), num_cycles=60)
    parallel_seed_test(lambda: parallel_env(short))
    render_test(lambda render_mode=None: parallel_to_aec(parallel_env(short, render_mode=render_mode)))


def test_render_draws_a_generated_city_from_its_seed(tmp_path):
    from PIL import Image

    from uam_torchrl.render import draw_city, main

    path = draw_city(7, tmp_path / "city7.png")
    assert Image.open(path).size == (480, 480)
    with pytest.raises(FileExistsError, match="exists already"):
        draw_city(7, path)
    with pytest.raises(SystemExit):
        main(["city=-1", f"out={tmp_path / 'x.png'}"])


def test_a_cities_trained_policy_evaluates_on_held_out_cities_and_on_one_map_file(tmp_path):
    """Training over cities, its evaluation on the held-out ones (each episode's city in
    eval_episodes.csv), then `evaluate checkpoint=<run> env.map_file=dallas`: the policy's weights on
    a map whose global state has another size (the critic's, which evaluation does not use)."""
    import csv

    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config
    from uam_torchrl.evaluate import evaluate_checkpoint
    from uam_torchrl.train import train

    register_configs()
    conf = str(Path(__file__).resolve().parents[1] / "conf")
    overrides = ["algo=commnet_mappo", "env=cities", "env.cities.train_seeds=[0,20]", "train=smoke", "logger=csv"]
    with initialize_config_dir(config_dir=conf, version_base=None):
        run = to_run_config(compose("config", overrides=[*overrides, "eval.episodes=4", "eval.num_envs=2"]))
    train(run, tmp_path / "run")
    rows = list(csv.DictReader((tmp_path / "run" / "eval_episodes.csv").open()))
    assert sorted({(int(r["episode"]), float(r["city_seed"])) for r in rows}) == [
        (k, 1_000_000.0 + k) for k in range(4)
    ]
    metrics, where = evaluate_checkpoint(
        tmp_path / "run", ["env.map_file=dallas", "eval.episodes=2", "eval.num_envs=2"]
    )
    assert where.name.endswith("_dallas") and metrics["episodes"] == 2
    assert "city_seed" not in (where / "eval_episodes.csv").read_text().splitlines()[0]


def test_greedy_reads_each_city_s_pads_from_the_global_state(tmp_path):
    """algo=greedy on cities: where the pads lie comes from the state (vertiport_position), which
    on a bank of one city gives the actions the map's own table gives on the one-map env."""
    from uam_torchrl.algorithms.greedy import EgocentricGlobalGreedyDispatcher
    from uam_torchrl.env.maps import generate_city

    seed = 1_000_001
    config = cities_config(eval_seeds=[seed, seed + 1], split="eval")
    num_pads, rate = city_draw(seed, config.cities)
    path = write_map(
        generate_city(num_pads, seed, mean_arrivals_per_h=rate, half_width_m=32_000.0), tmp_path / "c.yaml", command="t"
    )
    single = UAMEnv(
        EnvConfig(**{**config.__dict__, "cities": CitiesConfig(), "map_file": str(path)}), num_envs=3, seed=2
    )
    banked = UAMEnv(config, num_envs=3, seed=2)
    served = []
    for env in (banked, single):
        rule, td = EgocentricGlobalGreedyDispatcher(env), env.reset()
        for _ in range(env.num_steps):
            agents = td["agents"]
            td["agents", "action"] = rule(
                agents["observation"], td["state"], agents["action_mask"], agents["info", "position_m"]
            )
            td = env.step(td)["next"]
        served.append(td["info", "passengers_served"])
    assert torch.equal(*served) and served[0].sum() > 0
