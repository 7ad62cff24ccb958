"""The Hydra `env` and `obs` groups in conf/ are the EnvConfig defaults, checked key by key."""

import dataclasses
from pathlib import Path

import pytest
import torch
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
    with pytest.raises(ValueError, match="EnvConfig.obs_modee is not allowed: Key 'obs_modee' not in 'EnvConfig'"):
        env_config_from_mapping({"obs_modee": "pomdp"})
    with pytest.raises(ValueError, match="EnvConfig.demand.queue_capacity is not allowed: .*'many'"):
        env_config_from_mapping({"demand": {"queue_capacity": "many"}})
    with pytest.raises(ValueError, match="EnvConfig.obs_mode = 'full' is not allowed"):
        env_config_from_mapping({"obs_mode": "full"})


# name -> (algorithms, observabilities, seeds: one run each, or lists of seeds trained together)
EXPERIMENTS = {
    "paper_commnet": (["commnet_ctde", "hybrid", "dnn", "monte_carlo"], ["pomdp", "fomdp"], [0, 1, 2]),
    "paper_ctde": (["commnet_ctde", "iac", "dqn", "monte_carlo"], ["pomdp", "fomdp"], [0, 1, 2]),
    # make paper: POMDP over 10 seeds, two jobs of 5 together; the PPO learners over 5; FOMDP over 3 (issue #27)
    "paper": (
        ["iac", "commnet_ctde", "hybrid", "dnn", "commnet_mappo", "dqn", "greedy", "monte_carlo", "greedy_local"],
        ["pomdp"],
        [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9]],
    ),
    "paper_learners": (["commnet_ippo", "hybrid_mappo", "dnn_mappo"], ["pomdp"], [[0, 1, 2], [3, 4]]),
    "paper_fomdp": (
        ["iac", "commnet_ctde", "hybrid", "dnn", "commnet_mappo", "dqn", "monte_carlo"],
        ["fomdp"],
        [[0, 1, 2]],
    ),
    # issue #29: every operation on, 10 seeds together
    "operations": (
        ["commnet_mappo", "dnn_mappo", "greedy", "greedy_local", "monte_carlo"],
        ["pomdp"],
        [list(range(10))],
    ),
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
        if isinstance(seeds[0], list):  # seeds=[...] jobs, each its seeds trained together
            assert "seed" not in params and str(params.seeds) == ",".join(str(s).replace(" ", "") for s in seeds)
        else:
            assert "seeds" not in params and str(params.seed).split(",") == [str(seed) for seed in seeds]
        for algo in algos:  # every sweep runs the presets as users get them: defaults, labelled by the algorithm
            run = to_run_config(compose("config", overrides=[f"+experiment={name}", f"algo={algo}"]))
            assert run.algo.name == algo
            env_group = ["env=operations"] if name == "operations" else []  # its env group, else the default
            assert run.label is None and run.env == to_run_config(compose("config", overrides=env_group)).env


def test_the_scale_preset_is_100_aircraft_on_the_metro_map_with_k_nearest_aircraft():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["+experiment=scale"], return_hydra_config=True)
        assert cfg.hydra.sweeper.params.algo.split(",") == ["commnet_mappo", "monte_carlo", "greedy", "greedy_local"]
        assert str(cfg.hydra.sweeper.params.seed).split(",") == ["0", "1", "2"]
        run = to_run_config(compose("config", overrides=["+experiment=scale", "algo=commnet_mappo"]))
    assert (run.env.map_file, run.env.num_agents, run.env.observation.nearest_aircraft) == ("dfw_metro", 100, 8)
    assert run.env.observation.nearest_vertiports is None  # every pad, so a destination keeps its identity
    assert run.train.episodes == 4800 and run.train.num_envs == 16
    assert run.trainer.reward == "individual"  # each of 100 actors learns from its own reward
    assert run.trainer.entropy_coeff == 0.03  # with commnet_mappo's 0.01 the training services peak and fall here
    with initialize_config_dir(config_dir=str(CONF), version_base=None):  # the baselines ignore the learner's keys
        baseline = to_run_config(compose("config", overrides=["+experiment=scale", "algo=monte_carlo"]))
    assert baseline.trainer.name == "none" and not baseline.trainer.trainable
    assert run.train.keep_best == 25 and run.train.checkpoint_every == 25  # the best window's checkpoint


def test_the_scale_ctde_preset_is_the_scale_runs_of_commnet_ctde_with_its_measured_levers():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["+experiment=scale_ctde"], return_hydra_config=True)
        assert cfg.hydra.sweeper.params.algo == "commnet_ctde"
        assert str(cfg.hydra.sweeper.params.seed).split(",") == ["0", "1", "2", "3", "4"]
        run = to_run_config(compose("config", overrides=["+experiment=scale_ctde", "algo=commnet_ctde"]))
        scale = to_run_config(compose("config", overrides=["+experiment=scale", "algo=commnet_ctde"]))
    assert run.env == scale.env and run.eval == scale.eval
    # Training as the measured runs; which checkpoint is evaluated: the best on validation episodes
    # (docs/experiments/scripts/scale_learning.py --validation-seed 1 chose so afterwards for those runs).
    assert dataclasses.replace(run.train, keep_best_by="training") == scale.train
    assert (run.train.keep_best_by, run.train.validation_seed, run.train.validation_episodes) == ("validation", 1, None)
    assert (run.trainer.name, run.actor.name, run.critic.name) == ("td_ac", "commnet", "centralized")
    levers = {"updates_per_episode": 10, "normalize_advantage": True, "entropy_coeff": 0.01, "lr_actor": 3e-4}
    assert {key: getattr(run.trainer, key) for key in levers} == levers
    assert run.trainer.reward == "individual"  # +experiment=scale's, as the measured runs had it
    unchanged = {f: getattr(run.trainer, f) for f in vars(run.trainer) if f not in levers}
    assert unchanged == {f: getattr(scale.trainer, f) for f in vars(scale.trainer) if f not in levers}


def test_the_scale_prior_preset_is_the_scale_runs_with_the_rule_prior_and_its_measured_levers():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["+experiment=scale_prior"], return_hydra_config=True)
        assert cfg.hydra.sweeper.params.algo == "commnet_mappo"
        assert str(cfg.hydra.sweeper.params.seed).split(",") == [str(seed) for seed in range(10)]
        run = to_run_config(compose("config", overrides=["+experiment=scale_prior", "algo=commnet_mappo"]))
        scale = to_run_config(compose("config", overrides=["+experiment=scale", "algo=commnet_mappo"]))
        single = to_run_config(compose("config", overrides=["+experiment=scale_prior"]))  # one run, no -m
    assert single == run  # the learner the label names, not the default algo
    assert run.train == dataclasses.replace(scale.train, episodes=scale.train.episodes // 2)
    assert run.eval == scale.eval and run.label == "commnet_mappo (rule prior)"
    assert (run.actor.name, run.actor.prior, run.actor.prior_logit) == ("commnet", "greedy_local", 4.0)
    assert (run.critic.name, run.critic.share_params, run.critic.hidden) == ("independent", True, 64)
    assert run.trainer.entropy_coeff == 0.0 and run.trainer.reward == "individual"
    reward = dataclasses.replace(scale.env.reward, vertiport_visit=0.0, shaping_gamma=run.trainer.gamma)
    assert run.env == dataclasses.replace(scale.env, reward=reward)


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
    trainer = run.trainer
    assert trainer.name == "td_ac" and not trainer.on_policy
    assert trainer.replay and trainer.replay_size == 50_000 and trainer.replay_batch_size == 32
    assert (
        trainer.updates_per_episode is None
    )  # J, one update per UAM per finished episode (tests/test_td_actor_critic.py)
    assert trainer.gamma == 0.98 and trainer.lr_critic == 2.5e-3
    assert (run.actor.hidden, run.critic.hidden) == (64, 256)  # Table IV


def test_the_literal_preset_is_table_iv_and_the_stabilised_one_differs_in_three_switches():
    literal, preset = _composed("algo=commnet_ctde_literal"), _composed("algo=commnet_ctde")
    assert literal.algo.name == preset.algo.name == "commnet_ctde"
    assert literal.label == "commnet_ctde (literal)" and preset.label is None
    assert (literal.trainer.lr_actor, literal.trainer.importance_weight_clip, literal.env.reward.shaping) == (
        1e-2,
        None,
        "paper",
    )
    assert (preset.trainer.lr_actor, preset.trainer.importance_weight_clip, preset.env.reward.shaping) == (
        1e-4,
        1.0,
        "potential",
    )
    literal.trainer.lr_actor, literal.trainer.importance_weight_clip = (
        preset.trainer.lr_actor,
        preset.trainer.importance_weight_clip,
    )
    literal.env.reward.shaping = preset.env.reward.shaping
    assert literal.components == preset.components and literal.env == preset.env


PRESETS = sorted(p.stem for p in (CONF / "algo").glob("*.yaml"))


@pytest.mark.parametrize("algo", PRESETS)
def test_a_preset_picks_three_components_and_holds_only_what_differs_from_their_defaults(algo):
    from uam_torchrl.components import component_schema

    raw = yaml.safe_load((CONF / "algo" / f"{algo}.yaml").read_text())
    picked = {next(iter(entry)).lstrip("/"): next(iter(entry.values())) for entry in raw.pop("defaults")}
    assert sorted(picked) == ["actor", "critic", "trainer"]
    run = _composed(f"algo={algo}")
    for group, choice in picked.items():
        assert getattr(run, group).name == choice
        defaults = component_schema(group, choice)()
        for key, value in (raw.pop(group, None) or {}).items():
            assert getattr(defaults, key) != value, f"{algo}.yaml repeats {group}.{key}'s default {value!r}"
    assert raw.pop("algo") == {"name": run.algo.name}
    # what else a preset may set: its label, the rules it runs on, the teacher it imitates, how
    # (kickstarting) and which checkpoint it is evaluated at, none of them at its default
    assert set(raw) <= {"label", "env", "train"}
    train = raw.get("train", {})
    assert set(train) <= {"imitate", "imitation", "keep_best"}
    from uam_torchrl.config import ImitationConfig, TrainConfig

    if "keep_best" in train:
        assert train["keep_best"] != TrainConfig().keep_best
    for key, value in train.get("imitation", {}).items():
        assert getattr(ImitationConfig(), key) != value, f"{algo}.yaml repeats train.imitation.{key}'s default"


def test_every_registered_component_has_a_builder_that_imports():
    from uam_torchrl.algorithms import Algorithm
    from uam_torchrl.components import REGISTRY, builder

    for group, registered in REGISTRY.items():
        for name, entry in registered.items():
            assert entry.schema.__dataclass_fields__["name"].default == name
            if entry.builder is None:
                assert (group, name) == ("critic", "none")
                continue
            built = builder(group, name)
            assert callable(built)
            if group == "trainer":
                assert issubclass(built, Algorithm)
    assert [name for name, entry in REGISTRY["trainer"].items() if not entry.schema.trainable] == ["none"]


@pytest.mark.parametrize("trainer", ["td_ac", "ppo", "dqn", "none"])
def test_every_combination_either_builds_or_is_refused_by_name(trainer):
    """trainer × actor × critic: a run of every allowed triple builds on the env; every other one
    is refused before anything is built, naming the group that does not fit."""
    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.components import REGISTRY, Components
    from uam_torchrl.env import EnvConfig, UAMEnv

    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    # The plan is made for the evaluation it plays: this env's episodes.
    plays_here = {"oracle_plan": {"eval_seed": 0, "eval_episodes": 2, "eval_num_envs": 2, "time_limit_s": 1.0}}
    built = 0
    for actor in REGISTRY["actor"].values():
        for critic in REGISTRY["critic"].values():
            actor_config = actor.schema(**plays_here.get(actor.schema.name, {}))
            parts = Components(REGISTRY["trainer"][trainer].schema(), actor_config, critic.schema())
            try:
                parts.validate()
            except ValueError as refusal:
                assert "is not allowed" in str(refusal) and ("actor = " in str(refusal) or "critic = " in str(refusal))
                continue
            algo = build_algorithm(parts, env)
            env.set_seed(0)  # every rollout plays the same episodes: those oracle_plan planned
            with torch.no_grad():  # as the collector does
                batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
            assert algo.update(batch) == {} or algo.updates > 0
            built += 1
    # td_ac/ppo: 3 network actors × 2 critics; dqn: 3 actors; none: random, greedy, greedy_local, oracle_plan.
    assert built == {"td_ac": 6, "ppo": 6, "dqn": 3, "none": 4}[trainer]


def test_swapping_a_group_on_the_command_line_is_a_preset_without_its_file():
    composed, preset = _composed("algo=iac", "trainer=ppo"), _composed("algo=commnet_ippo")
    assert composed.components == preset.components  # CommNet + independent critics + own reward, under PPO
    hybrid_ppo = _composed("algo=commnet_mappo", "actor=hybrid")
    assert hybrid_ppo.components == _composed("algo=hybrid_mappo").components


def test_env_operations_turns_every_operation_on_and_the_default_leaves_them_off():
    """env=operations: the reserve, capacity, charging curve and demand profile of
    conf/env/operations.yaml; the default env group is EnvConfig's defaults, every operation off."""
    from uam_torchrl.env import EnvConfig, UAMEnv
    from uam_torchrl.env.invariants import InvariantChecker

    operations = _composed("algo=greedy_local", "env=operations").env
    assert (operations.reserve.soc, operations.battery.taper_soc, operations.demand.profile) == (
        0.2,
        0.8,
        "nhts_weekday",
    )
    assert (operations.capacity.fatos, operations.capacity.stands, operations.capacity.chargers) == (1, 4, 2)
    assert (operations.demand.start_hour, operations.demand.start_hour_max) == (6.0, 20.0)
    default = _composed("algo=greedy_local").env
    assert default == EnvConfig(obs_mode=default.obs_mode)
    env = UAMEnv(operations, num_envs=4, seed=0)
    assert env.capacity_on and env.config.reserve.enabled
    check, td = InvariantChecker(env), env.reset()
    from uam_torchrl.algorithms.fixed import fixed_policy

    policy = fixed_policy("greedy", env)
    for _ in range(60):
        out, td = env.step_and_maybe_reset(policy(td))
        assert check.transition(out, out["next"]) == []


def test_the_learned_vs_rule_preset_starts_each_learner_from_greedy_local_and_runs_the_rules_as_they_are():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["+experiment=learned_vs_rule"], return_hydra_config=True)
        params = cfg.hydra.sweeper.params
        assert str(params.seeds) == "[0,1,2,3,4],[5,6,7,8,9]" and str(params.obs) == "pomdp"
        default_env = to_run_config(compose("config")).env
        runs = {
            algo: to_run_config(compose("config", overrides=["+experiment=learned_vs_rule", f"algo={algo}"]))
            for algo in params.algo.split(",")
        }
    learned = {algo: run for algo, run in runs.items() if run.trainer.trainable}
    assert sorted(learned) == [
        "commnet_ctde_imitation",
        "commnet_ctde_kickstart",
        "commnet_mappo_imitation",
        "commnet_mappo_imitation_queues",
    ]
    assert len({run.label for run in learned.values()}) == 4  # the report keeps them apart
    kickstart = learned["commnet_ctde_kickstart"].train
    assert (kickstart.imitation.kickstart, kickstart.imitation.kickstart_iterations) == (1.0, 86)
    assert kickstart.keep_best == 20
    assert learned["commnet_ctde_imitation"].train.imitation.kickstart == 0
    for algo, run in runs.items():
        assert run.train.episodes == 11000
        assert run.train.imitate == ("greedy_local" if algo in learned else None)
        queues = algo == "commnet_mappo_imitation_queues"
        assert run.env.observation.vertiport_queues is queues
        if not queues:  # the reference rule and the other learners see the paper's observation
            assert run.env == default_env
    assert runs["greedy_local"].label is None and runs["greedy_local"].algo.name == "greedy_local"


@pytest.mark.parametrize(
    "name, algos, env_check",
    [
        # issue #46: the imitation presets under env=operations, beside greedy_local, 11 000 episodes
        (
            "operations_imitation",
            ["greedy_local", "commnet_mappo_imitation", "commnet_mappo_imitation_queues"],
            lambda env: env.reserve.enabled and env.capacity.stands == 4,
        ),
        # issue #47: every setting over generated cities, evaluated on the held-out ones
        (
            "cities",
            ["greedy_local", "greedy", "monte_carlo", "commnet_mappo_cities", "commnet_ctde"],
            lambda env: env.cities.enabled and env.observation.frame == "egocentric",
        ),
    ],
)
def test_the_beyond_the_paper_presets_sweep_their_settings(name, algos, env_check):
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=[f"+experiment={name}"], return_hydra_config=True)
        params = cfg.hydra.sweeper.params
        assert params.algo.split(",") == algos and str(params.seeds) == "[0,1,2,3,4,5,6,7,8,9]"
        for algo in algos:
            run = to_run_config(compose("config", overrides=[f"+experiment={name}", f"algo={algo}"]))
            assert env_check(run.env), algo
            if name == "operations_imitation":
                assert run.train.episodes == 11_000
            if algo.endswith(("imitation", "imitation_queues", "cities")):
                assert run.train.imitate == "greedy_local" and run.algo.name == "commnet_mappo"


def test_the_cities_preset_alone_flies_what_env_cities_sets():
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        alone = to_run_config(compose("config", overrides=["algo=commnet_mappo_cities"])).env
        with_group = to_run_config(compose("config", overrides=["env=cities", "algo=commnet_mappo_cities"])).env
    assert alone == with_group and alone.cities.enabled
