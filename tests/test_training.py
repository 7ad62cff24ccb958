"""Training, evaluation, checkpoints and the Hydra entry point, on tiny presets."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.checkpoint import load_checkpoint, save_checkpoint
from uam_torchrl.cli import algorithm_presets, untrained_presets
from uam_torchrl.components import CentralizedCriticConfig, Components, MLPActorConfig, TDActorCriticConfig
from uam_torchrl.config import register_configs, to_run_config
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.eval_agents import read_evaluation
from uam_torchrl.evaluate import run_episodes
from uam_torchrl.report.runs import REQUIRED_METRICS
from uam_torchrl.train import train

ROOT = Path(__file__).resolve().parents[1]
register_configs()
# What the report requires of a metrics.json, and the spreads beside the means.
METRIC_KEYS = {*REQUIRED_METRICS, "services_per_episode_std", "reward_per_episode_std"}


def compose_run(*overrides: str):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            "config", overrides=["train=smoke", "logger=csv", "eval.episodes=2", "eval.num_envs=2", *overrides]
        )
    return to_run_config(cfg)


def check_metrics(path: Path, algo: str, obs: str, episodes: int = 2):
    """metrics.json at ``path`` (summaries only) with its per-agent arrays from eval_agents.csv."""
    from uam_torchrl.eval_agents import PER_AGENT_KEYS
    from uam_torchrl.rundir import AGENTS_CSV

    assert not PER_AGENT_KEYS & json.loads(path.read_text()).keys()  # they are in eval_agents.csv
    assert (path.parent / AGENTS_CSV).read_text().count("\n") == 1 + 10  # header + one row per agent
    metrics = read_evaluation(path.parent)
    assert METRIC_KEYS <= metrics.keys()
    assert (metrics["algo"], metrics["obs"], metrics["episodes"]) == (algo, obs, episodes)
    for name in ("services", "landings", "vertiport_types"):
        assert len(metrics["per_agent"][name]) == 10
    assert metrics["services_per_episode"] >= 0
    return metrics


def run_py(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "run.py"), *args], capture_output=True, text=True, cwd=cwd)


def preset_name_and_label(preset: str) -> tuple[str, str]:
    """The algorithm name and label a preset's rows carry: a variant (the literal reading, the
    imitation presets) keeps its algorithm's name and has its own label."""
    raw = OmegaConf.load(Path(__file__).parents[1] / "conf" / "algo" / f"{preset}.yaml")
    return raw.algo.name, raw.get("label") or raw.algo.name


# oracle_plan solves a MIP per evaluation episode: tests/test_oracle.py runs it on a short episode.
TRAINED_HERE = [a for a in algorithm_presets() if a != "oracle_plan"]
EVERY_SETTING = [(a, "pomdp") for a in TRAINED_HERE] + [("commnet_ctde", "fomdp")]


@pytest.fixture(scope="module")
def every_setting(tmp_path_factory) -> Path:
    """Every preset in POMDP and the proposed method in FOMDP, each a smoke run of `run.py -m` (one
    process per observability: the start-up is paid twice, not 14 times). Videos: tests/test_render.py."""
    sweep = tmp_path_factory.mktemp("every_setting")
    common = ["train=smoke", "logger=csv", "eval.episodes=2", "eval.num_envs=2", "eval.video=false"]
    subdir = "hydra.sweep.subdir=${hydra:runtime.choices.algo}_${env.obs_mode}"
    for obs, algos in (("pomdp", TRAINED_HERE), ("fomdp", ["commnet_ctde"])):
        done = run_py(sweep, "-m", f"algo={','.join(algos)}", f"obs={obs}", *common, f"hydra.sweep.dir={sweep}", subdir)
        assert done.returncode == 0, done.stderr[-3000:]
    return sweep


@pytest.mark.slow
@pytest.mark.parametrize("algo,obs", EVERY_SETTING)
def test_every_algorithm_trains_and_evaluates_through_run_py(every_setting, algo, obs):
    run_dir = every_setting / f"{algo}_{obs}"
    name, label = preset_name_and_label(algo)
    assert check_metrics(run_dir / "metrics.json", name, obs)["label"] == label
    assert not (run_dir / "eval_episode0.gif").exists()  # eval.video=false
    assert (run_dir / "checkpoints" / "latest.pt").is_file()
    assert (run_dir / "eval_episodes.csv").read_text().count("\n") == 1 + 2 * 10
    learned = {"dqn": ("loss_q", "grad_norm_q", "epsilon"), **dict.fromkeys(untrained_presets())}.get(
        algo, ("loss_actor", "loss_critic", "grad_norm_actor", "grad_norm_critic")
    )
    if algo in ("commnet_ctde", "commnet_ctde_literal", "hybrid", "dnn", "iac"):
        learned = (*learned, "entropy", "td_error_mean", "explained_variance")
    if algo.endswith(("mappo", "ippo")):  # PPO's diagnostics (actor_critic.DIAGNOSTICS)
        learned = (*learned, "entropy", "approx_kl", "clip_fraction", "explained_variance")
    if learned is None:
        assert not (run_dir / "train_log.csv").exists()  # nothing to train
    else:
        log = (run_dir / "train_log.csv").read_text().splitlines()
        assert len(log) == 1 + 2  # header + 2 iterations (4 episodes, 2 in parallel)
        for column in ("episode_reward", "services", "landings", "vertiport_types", "agent_frames_per_s", *learned):
            assert column in log[0].split(",")


@pytest.mark.slow
def test_run_py_never_overwrites_a_finished_run(tmp_path, finished_run):
    """From the shell, a finished run's directory is refused and left as it was (the other refusals
    from the shell and in-process: tests/test_cli_errors.py)."""
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    before = {p: p.stat().st_mtime_ns for p in run_dir.rglob("*")}
    again = run_py(tmp_path, "train=smoke", "logger=csv", "eval.episodes=2", f"hydra.run.dir={run_dir}")
    assert again.returncode == 2 and "results are never overwritten" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in run_dir.rglob("*")} == before


@pytest.mark.slow
def test_a_composed_algorithm_trains_under_its_own_name(tmp_path):
    """Hybrid actors under PPO: a command line, not a file; the run says what it is."""
    done = run_py(
        tmp_path,
        "algo=commnet_mappo",
        "actor=hybrid",
        "train=smoke",
        "logger=csv",
        "eval.episodes=2",
        "eval.num_envs=2",
        "eval.video=false",
        f"hydra.run.dir={tmp_path / 'run'}",
    )
    assert done.returncode == 0, done.stderr[-2000:]
    check_metrics(tmp_path / "run" / "metrics.json", "commnet_mappo+actor.hybrid", "pomdp")
    saved = to_run_config(OmegaConf.load(tmp_path / "run" / "config.yaml"))
    assert (saved.trainer.name, saved.actor.name, saved.critic.name) == ("ppo", "hybrid", "centralized")


def test_config_errors_in_process():
    with pytest.raises(Exception, match="Could not find 'actor/transformer'"):
        compose_run("actor=transformer")
    with pytest.raises(ValueError, match="actor = 'random' with trainer = 'td_ac' is not allowed"):
        compose_run("actor=random")
    with pytest.raises(ValueError, match="critic = 'none' with trainer = 'ppo' is not allowed"):
        compose_run("algo=commnet_mappo", "critic=none")
    with pytest.raises(ValueError, match="train.num_envs = 0 is not allowed"):
        compose_run("train.num_envs=0")


def handmade_batch(env, reward, terminated, action):
    b, j = 3, env.num_agents
    td = env.reset()
    batch = TensorDict(
        {
            "agents": {
                "observation": td["agents", "observation"],
                "action_mask": td["agents", "action_mask"],
                "action": torch.full((b, j), action),
            },
            "state": td["state"],
            "next": {
                "state": td["state"],
                "agents": {"reward": torch.full((b, j, 1), reward), "observation": td["agents", "observation"]},
                "done": torch.full((b, 1), terminated),
                "terminated": torch.full((b, 1), terminated),
            },
        },
        batch_size=[b],
    )
    return batch[:, None]  # (num_envs, T=1)


def test_td_actor_critic_update_has_the_right_target_and_sign():
    env = UAMEnv(EnvConfig(num_agents=2), num_envs=3, seed=0)
    config = Components(
        TDActorCriticConfig(replay=False, importance_weight_clip=None, lr_actor=1e-3, lr_critic=1e-2, gamma=0.98),
        MLPActorConfig(),
        CentralizedCriticConfig(),
    )
    algo = build_algorithm(config, env)
    value_c = 0.5
    with torch.no_grad():  # V(s) = 0.5 for every state
        for p in algo.critic.parameters():
            p.zero_()
        algo.critic.module.net[-1].bias.fill_(value_c)
    batch = handmade_batch(env, reward=1.0, terminated=False, action=0)  # HOLD: valid on a pad
    with torch.no_grad():
        before = algo.policy(batch.reshape(-1).clone())
    log_prob_before = before["agents", "action_log_prob"].clone()
    policy_log_prob = algo.policy.get_dist(batch.reshape(-1).clone()).log_prob(batch["agents", "action"].reshape(-1, 2))
    batch.set(("agents", "action_log_prob"), policy_log_prob.detach().reshape(3, 1, 2))
    logs = algo.update(batch)
    expected = 1.0 + 0.98 * value_c - value_c  # δ = r + γ V(s') − V(s)
    assert logs["td_error_mean"] == pytest.approx(expected, abs=1e-5)
    assert logs["loss_critic"] == pytest.approx(expected**2, rel=1e-4)
    # δ > 0: the taken action became more likely, and V(s) moved up toward its target.
    with torch.no_grad():
        after = algo.policy.get_dist(batch.reshape(-1).clone()).log_prob(batch["agents", "action"].reshape(-1, 2))
        value_after = algo.critic(batch.reshape(-1).clone())["agents", "state_value"]
    assert (after > policy_log_prob.detach()).all()
    assert (value_after > value_c).all()
    assert log_prob_before.shape == (3, 2)
    # At the end of an episode there is no bootstrap: δ = r − V(s).
    algo = build_algorithm(config, env)
    with torch.no_grad():
        for p in algo.critic.parameters():
            p.zero_()
        algo.critic.module.net[-1].bias.fill_(value_c)
    terminal = handmade_batch(env, reward=1.0, terminated=True, action=0)
    terminal.set(("agents", "action_log_prob"), torch.zeros(3, 1, 2))
    assert algo.update(terminal)["td_error_mean"] == pytest.approx(1.0 - value_c, abs=1e-5)


@pytest.mark.slow
def test_checkpoint_round_trip_and_resume(tmp_path):
    run = compose_run("algo=commnet_ctde", "train.episodes=4", "train.checkpoint_every=1")
    first = train(run, tmp_path)
    state = load_checkpoint(tmp_path)
    assert state["iteration"] == 2 and state["episodes"] == 4
    env = UAMEnv(run.env, num_envs=1, seed=0)
    algo = build_algorithm(run, env)
    algo.load_state_dict(state["algo"])
    reloaded = algo.state_dict()
    for part in ("actor", "critic"):
        for key, value in state["algo"][part].items():
            assert torch.equal(reloaded[part][key], value), key
    assert reloaded["actor_optimizer"]["state"].keys() == state["algo"]["actor_optimizer"]["state"].keys()
    for k, v in state["algo"]["actor_optimizer"]["state"][0].items():
        assert torch.equal(reloaded["actor_optimizer"]["state"][0][k], v)
    # Evaluation of a checkpoint is deterministic for a fixed seed.
    a = run_episodes(algo.policy, run.env, run.eval)
    b = run_episodes(algo.policy, run.env, run.eval)
    assert all(torch.equal(a[k], b[k]) for k in a)
    # A finished run cannot be resumed; a longer one continues the frame count and appends its log.
    with pytest.raises(ValueError, match="finished run"):
        train(run, tmp_path, resume=True)
    (tmp_path / "metrics.json").rename(tmp_path / "metrics_first.json")
    longer = compose_run("algo=commnet_ctde", "train.episodes=8", "train.checkpoint_every=1")
    train(longer, tmp_path, resume=True)
    state = load_checkpoint(tmp_path)
    assert state["iteration"] == 4 and state["episodes"] == 8
    rows = (tmp_path / "train_log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "3", "4"]
    assert first["algo"] == "commnet_ctde"


def test_checkpoints_are_written_atomically(tmp_path, monkeypatch):
    save_checkpoint(tmp_path, {"iteration": 1, "config": {}, "algo": {}, "value": 1}, 1)

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", crash)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(tmp_path, {"iteration": 2, "config": {}, "algo": {}, "value": 2}, 2)
    assert load_checkpoint(tmp_path)["value"] == 1  # the previous checkpoint survives intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["iter_000001.pt", "latest.pt"]  # no temp files left


@pytest.mark.slow
def test_evaluate_cli_writes_metrics_next_to_the_run(tmp_path, capsys):
    run = compose_run("algo=dnn")
    train(run, tmp_path)
    cmd = [sys.executable, "-m", "uam_torchrl.evaluate", f"checkpoint={tmp_path}", "eval.episodes=3", "eval.num_envs=3"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    out = tmp_path / "evaluations" / "iter000002_seed2023_episodes3" / "metrics.json"
    metrics = check_metrics(out, "dnn", "pomdp", episodes=3)
    # The same command again is refused (its metrics are never overwritten), and overrides are Hydra's:
    # a key the run's config does not have is refused by name, before anything runs. In-process: the
    # CLI's exit with its one line, as `python -m` gives it (the command itself ran above).
    from uam_torchrl.evaluate import main as evaluate_main

    capsys.readouterr()  # the training's progress bars
    for argv, message in (
        (cmd[3:], "never overwritten"),
        ([cmd[3], "eval.episodez=3"], "Could not override 'eval.episodez'"),
    ):
        with pytest.raises(SystemExit) as refused:
            evaluate_main(argv)
        lines = capsys.readouterr().err.strip().splitlines()
        assert refused.value.code == 2 and len(lines) == 1 and message in lines[0], lines
    assert read_evaluation(out.parent) == metrics
    assert metrics["eval_exploration"] == "deterministic"
    # Sampled actions, as in training: a directory of their own beside the first evaluation.
    from uam_torchrl.evaluate import evaluate_checkpoint

    sampled, target = evaluate_checkpoint(tmp_path, {"eval": {"episodes": 3, "num_envs": 3, "exploration": "random"}})
    assert target.name == "iter000002_seed2023_episodes3_random" and sampled["eval_exploration"] == "random"
    with pytest.raises(
        ValueError,
        match=r"eval.exploration = 'greedy' is not allowed; expected one of "
        r"\['deterministic', 'random'\]",
    ):
        evaluate_checkpoint(tmp_path, {"eval": {"exploration": "greedy"}})


@pytest.mark.slow
def test_offline_loggers_write_their_files(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_SILENT", "true")
    run = compose_run("algo=dnn", "logger=[wandb,tensorboard]")
    assert run.logger.wandb and run.logger.tensorboard and run.logger.wandb_mode == "offline"
    train(run, tmp_path)
    offline_runs = list((tmp_path / "wandb").glob("offline-run-*/run-*.wandb"))
    assert len(offline_runs) == 1 and offline_runs[0].stat().st_size > 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = list((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    assert len(events) == 1
    accumulator = EventAccumulator(str(events[0].parent))
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    assert {"train/episode_reward", "train/services", "train/loss_actor", "time/update_s"} <= tags
    assert len(accumulator.Scalars("train/services")) == 2  # one point per iteration
    assert [e.step for e in accumulator.Scalars("eval/services_per_episode")] == [2]  # once, at the last one


@pytest.mark.slow
def test_evaluation_files_agree_with_each_other(tmp_path):
    import csv
    import gzip

    from uam_torchrl.evaluate import evaluate_to, jain_index

    run = compose_run("algo=monte_carlo", "eval.episodes=3", "eval.num_envs=3")
    env = UAMEnv(run.env, num_envs=1, seed=0)
    metrics = evaluate_to(tmp_path, build_algorithm(run, env).policy, run)
    with open(tmp_path / "eval_episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    with gzip.open(tmp_path / "eval_steps.csv.gz", "rt") as f:
        steps = list(csv.DictReader(f))
    agents, horizon = run.env.num_agents, env.num_steps
    assert len(episodes) == 3 * agents and len(steps) == 3 * (horizon + 1) * agents
    energy = torch.tensor([float(r["energy_kwh"]) for r in steps]).view(3, horizon + 1, agents)
    minimum = torch.tensor([float(r["min_energy_kwh"]) for r in episodes]).view(3, agents)
    assert torch.allclose(energy.amin(1), minimum, atol=1e-3)
    assert metrics["min_soc"] == pytest.approx(
        (minimum / run.env.battery.capacity_kwh).amin(-1).mean().item(), abs=1e-5
    )
    assert torch.allclose(torch.tensor(metrics["energy_kwh_over_time"]), energy.mean(0).T, atol=1e-3)
    assert {int(float(r["action"])) for r in steps if r["step"] == "0"} == {-1}
    assert jain_index(torch.tensor([2.0, 2.0])) == 1.0 and jain_index(torch.tensor([1.0, 0.0])) == 0.5
    assert jain_index(torch.zeros(3)) is None


def test_best_window_iteration_picks_the_best_window_that_ends_on_a_checkpoint(tmp_path):
    from uam_torchrl.checkpoint import best_window_iteration
    from uam_torchrl.rundir import iteration_file

    services = [1.0, 2.0, 9.0, 9.0, 3.0, 3.0, 8.0]
    for k in (2, 6):  # no checkpoint after iteration 4: the best window (3, 4) cannot be chosen
        iteration_file(tmp_path, k).touch()
    assert best_window_iteration(services, 2, tmp_path) == 6
    iteration_file(tmp_path, 4).touch()
    assert best_window_iteration(services, 2, tmp_path) == 4
    assert best_window_iteration([5.0, 5.0, 5.0, 5.0], 2, tmp_path) == 2  # a tie: the first
    assert best_window_iteration(services, 8, tmp_path) is None  # shorter than one window


@pytest.mark.slow
def test_keep_best_evaluates_the_checkpoint_of_the_best_training_window(tmp_path, monkeypatch):
    import csv

    import uam_torchrl.train as training
    from uam_torchrl.evaluate import evaluate_checkpoint
    from uam_torchrl.rundir import iteration_file

    evaluated = []

    def recording_evaluate_to(directory, policy, run, **kwargs):
        evaluated.append({k: v.clone() for k, v in policy.state_dict().items()})
        return real_evaluate_to(directory, policy, run, **kwargs)

    real_evaluate_to = training.evaluate_to
    monkeypatch.setattr(training, "evaluate_to", recording_evaluate_to)
    # 3 iterations, windows of 2: the one window ends at iteration 2, so the last iterate (3) is not it.
    run = compose_run("algo=dnn", "train.episodes=6", "train.keep_best=2", "eval.video=false")
    metrics = train(run, tmp_path)
    with (tmp_path / "train_log.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 3
    assert (metrics["evaluated_iteration"], metrics["keep_best"]) == (2, 2)
    assert read_evaluation(tmp_path) == metrics  # metrics.json and eval_agents.csv, as evaluate_to returned them
    checkpoints = tmp_path / "checkpoints"
    actor = {k: torch.load(iteration_file(checkpoints, k), weights_only=False)["algo"]["actor"] for k in (2, 3)}
    policy = evaluated[0]
    assert all(torch.equal(policy[name], value) for name, value in actor[2].items())
    assert not all(torch.equal(policy[name], value) for name, value in actor[3].items())
    best, _ = evaluate_checkpoint(iteration_file(checkpoints, 2), {"eval": {"video": False}}, tmp_path / "again")
    for key in ("services_per_episode", "reward_per_episode", "per_agent"):
        assert best[key] == metrics[key]
    # Without keep_best, metrics.json has neither field and the last iterate is evaluated, as before.
    (tmp_path / "plain").mkdir()
    plain = train(compose_run("algo=dnn", "train.episodes=6", "eval.video=false"), tmp_path / "plain")
    assert "evaluated_iteration" not in plain
    last_actor = torch.load(iteration_file(tmp_path / "plain" / "checkpoints", 3), weights_only=False)["algo"]["actor"]
    assert all(torch.equal(evaluated[1][name], value) for name, value in last_actor.items())


@pytest.mark.slow
def test_keep_best_by_validation_evaluates_the_checkpoint_that_serves_most_on_validation_episodes(
    tmp_path, monkeypatch
):
    import uam_torchrl.train as training
    from uam_torchrl.evaluate import evaluate_checkpoint
    from uam_torchrl.rundir import iteration_file

    overrides = (
        "algo=dnn",
        "train.episodes=8",
        "train.keep_best=1",
        "train.keep_best_by=validation",
        "eval.video=false",
    )
    # The scores of the real validation: one per checkpoint (iterations 1-4), each what an evaluation of
    # that checkpoint on the validation seed gives (the path docs/experiments/scripts/scale_learning.py
    # takes for old runs).
    for name in ("real", "designed"):
        (tmp_path / name).mkdir()
    metrics = train(compose_run(*overrides), tmp_path / "real")
    checkpoints = tmp_path / "real" / "checkpoints"
    assert list(metrics["validation_services"]) == ["1", "2", "3", "4"] and metrics["validation_seed"] == 1
    scores = {int(k): v for k, v in metrics["validation_services"].items()}
    assert metrics["evaluated_iteration"] == max(scores, key=scores.get)
    again, _ = evaluate_checkpoint(
        iteration_file(checkpoints, 3), {"eval": {"seed": 1, "video": False}}, tmp_path / "v"
    )
    assert again["services_per_episode"] == scores[3]

    # The choice follows the scores, whatever they are: here iteration 2's.
    designed = iter([1.0, 5.0, 2.0, 0.5])
    monkeypatch.setattr(training, "validation_services", lambda policy, run: next(designed))
    evaluated = []
    real_evaluate_to = training.evaluate_to

    def recording_evaluate_to(directory, policy, run, **kwargs):
        evaluated.append({k: v.clone() for k, v in policy.state_dict().items()})
        return real_evaluate_to(directory, policy, run, **kwargs)

    monkeypatch.setattr(training, "evaluate_to", recording_evaluate_to)
    chosen = train(compose_run(*overrides), tmp_path / "designed")
    assert (chosen["evaluated_iteration"], chosen["keep_best_by"]) == (2, "validation")
    actor = torch.load(iteration_file(tmp_path / "designed" / "checkpoints", 2), weights_only=False)["algo"]["actor"]
    assert all(torch.equal(evaluated[0][name], value) for name, value in actor.items())
