"""The Hydra `env` and `obs` groups in conf/ are the EnvConfig defaults, checked key by key."""

from pathlib import Path

import pytest
import yaml

from uam_torchrl.env import EnvConfig
from uam_torchrl.env.config import env_config_from_mapping

CONF = Path(__file__).resolve().parents[1] / "conf"


def test_env_group_matches_the_dataclass_defaults():
    assert env_config_from_mapping(yaml.safe_load((CONF / "env" / "dallas.yaml").read_text())) == EnvConfig()


@pytest.mark.parametrize("mode", ["pomdp", "fomdp"])
def test_obs_group_sets_the_observability(mode):
    text = (CONF / "obs" / f"{mode}.yaml").read_text()
    assert text.startswith("# @package env")
    env = yaml.safe_load((CONF / "env" / "dallas.yaml").read_text())
    env.update(yaml.safe_load(text))
    assert env_config_from_mapping(env).obs_mode == mode


def test_mistyped_keys_and_values_are_named():
    with pytest.raises(ValueError, match="at 'obs_modee': Key 'obs_modee' not in 'EnvConfig'"):
        env_config_from_mapping({"obs_modee": "pomdp"})
    with pytest.raises(ValueError, match="at 'demand.queue_capacity'.*'many'"):
        env_config_from_mapping({"demand": {"queue_capacity": "many"}})
    with pytest.raises(ValueError, match="EnvConfig.obs_mode = 'full' is not allowed"):
        env_config_from_mapping({"obs_mode": "full"})


# name -> (algorithms, observabilities, seeds)
EXPERIMENTS = {
    "paper_commnet": (["commnet_ctde", "hybrid", "dnn", "monte_carlo"], ["pomdp", "fomdp"], 3),
    "paper_ctde": (["commnet_ctde", "iac", "dqn", "monte_carlo"], ["pomdp", "fomdp"], 3),
    # make paper: the headline comparisons in POMDP over 5 seeds, the rest over 3 (issue #8)
    "paper": (["iac", "commnet_ctde", "hybrid", "dnn", "commnet_mappo", "dqn", "greedy", "monte_carlo"], ["pomdp"], 5),
    "paper_learners": (["commnet_ippo", "hybrid_mappo", "dnn_mappo"], ["pomdp"], 3),
    "paper_fomdp": (["iac", "commnet_ctde", "hybrid", "dnn", "commnet_mappo", "dqn", "monte_carlo"], ["fomdp"], 3),
}


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_experiment_presets_sweep_the_paper_groups(name):
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    algos, observabilities, seeds = EXPERIMENTS[name]
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=[f"+experiment={name}"], return_hydra_config=True)
        params = cfg.hydra.sweeper.params
        assert params.algo.split(",") == algos
        assert str(params.obs).split(",") == observabilities
        assert str(params.seed).split(",") == [str(seed) for seed in range(seeds)]
        for algo in algos:  # every sweep runs the presets as users get them: defaults, labelled by the algorithm
            run = to_run_config(compose("config", overrides=[f"+experiment={name}", f"algo={algo}"]))
            assert run.algo.name == algo
            assert run.label is None and run.env == to_run_config(compose("config")).env


def test_the_scale_preset_is_100_aircraft_on_the_metro_map_with_k_nearest_aircraft():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["+experiment=scale"], return_hydra_config=True)
        assert cfg.hydra.sweeper.params.algo.split(",") == ["commnet_mappo", "monte_carlo", "greedy"]
        assert str(cfg.hydra.sweeper.params.seed).split(",") == ["0", "1", "2"]
        run = to_run_config(compose("config", overrides=["+experiment=scale", "algo=commnet_mappo"]))
    assert (run.env.map_file, run.env.num_agents, run.env.observation.nearest_aircraft) == ("dfw_metro", 100, 8)
    assert run.env.observation.nearest_vertiports is None  # every pad, so a destination keeps its identity
    assert run.train.episodes == 4800 and run.train.num_envs == 16
    assert run.algo.reward == "individual"  # each of 100 actors learns from its own reward
    assert run.algo.entropy_coeff == 0.03  # with commnet_mappo's 0.01 the training services peak and fall here
    assert run.train.keep_best == 25 and run.train.checkpoint_every == 25  # the best window's checkpoint


def test_make_paper_runs_the_three_sweeps():
    makefile = (CONF.parent / "Makefile").read_text()
    assert "PAPER_SWEEPS ?= paper paper_fomdp paper_learners" in makefile


def test_the_launcher_configs_compose():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        slurm = compose("config", overrides=["hydra/launcher=slurm"], return_hydra_config=True).hydra.launcher
        assert slurm._target_.endswith("SlurmLauncher") and slurm.cpus_per_task == 2
        joblib = compose("config", overrides=["hydra/launcher=joblib"], return_hydra_config=True).hydra.launcher
        assert joblib._target_.endswith("JoblibLauncher")


def _composed(*overrides):
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return to_run_config(compose("config", overrides=list(overrides)))


@pytest.mark.parametrize("algo", ["commnet_ctde", "commnet_ctde_literal", "hybrid", "dnn", "iac"])
def test_td_presets_run_algorithm_1s_schedule(algo):
    run = _composed(f"algo={algo}", "env.num_agents=7")
    assert run.algo.replay and run.algo.replay_size == 50_000 and run.algo.replay_batch_size == 32
    assert run.algo.updates_per_episode == 7  # J, one update per UAM per finished episode
    assert run.algo.gamma == 0.98 and run.algo.lr_critic == 2.5e-3


def test_the_literal_preset_is_table_iv_and_the_stabilised_one_differs_in_three_switches():
    literal, preset = _composed("algo=commnet_ctde_literal"), _composed("algo=commnet_ctde")
    assert literal.algo.name == preset.algo.name == "commnet_ctde"
    assert literal.label == "commnet_ctde (literal)" and preset.label is None
    assert (literal.algo.lr_actor, literal.algo.importance_weight_clip, literal.env.reward.shaping) == (
        1e-2,
        None,
        "paper",
    )
    assert (preset.algo.lr_actor, preset.algo.importance_weight_clip, preset.env.reward.shaping) == (
        1e-4,
        1.0,
        "potential",
    )
    literal.algo.lr_actor, literal.algo.importance_weight_clip = (
        preset.algo.lr_actor,
        preset.algo.importance_weight_clip,
    )
    literal.env.reward.shaping = preset.env.reward.shaping
    assert literal.algo == preset.algo and literal.env == preset.env
