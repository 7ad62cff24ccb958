"""Memory is sized before it is used: the estimate of one episode-step is what a rollout holds, and
an evaluation or a training batch that would not fit is refused in one line naming what fits."""

from __future__ import annotations

import pytest
import torch

from uam_torchrl import cli, memory
from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.memory import check_evaluation_fits, check_training_fits, env_step_bytes


def _run(overrides: list[str]):
    return cli.composed_run(cli.compose_config(overrides))


SMOKE = ["train=smoke", "logger=csv", "eval.episodes=2", "eval.num_envs=2", "eval.video=false"]


@pytest.mark.parametrize("algo", ["commnet_ctde", "dqn"])
def test_the_estimate_of_an_episode_step_is_what_a_rollout_holds(algo):
    """Exactly: every observation leaf twice, action, reward, done twice, and the policy's outputs
    (logits and log-probability, or DQN's action values and the chosen one)."""
    from uam_torchrl.algorithms import build_algorithm

    run = _run([f"algo={algo}", "env.num_agents=4", "env.episode_length_s=150"])
    env = UAMEnv(run.env, num_envs=3, seed=0)
    rollout = env.rollout(env.num_steps, policy=build_algorithm(run, env).policy, break_when_any_done=False)
    assert rollout.bytes() == env_step_bytes(env) * 3 * env.num_steps
    assert env_step_bytes(env) == env_step_bytes(UAMEnv(run.env, num_envs=1, seed=0))  # per environment


def test_an_evaluation_that_does_not_fit_is_refused_with_the_num_envs_that_does(monkeypatch):
    step_bytes, steps = 1_000_000, 120  # 1 MB per episode-step: 240 MB per episode at the stacking peak
    eval_config = EvalConfig(episodes=100, num_envs=100)
    check_evaluation_fits(step_bytes, steps, eval_config, "cpu", free=int(30e9))  # 24 GB needed, 24 GB usable
    with pytest.raises(ValueError) as refused:
        check_evaluation_fits(step_bytes, steps, eval_config, "cpu", free=int(10e9))
    message = str(refused.value)
    assert message.startswith(
        "eval.num_envs = 100 is not allowed here: a round of 100 episodes would take about 24.0 GB"
    )
    assert message.endswith("more than 80% of the 10.0 GB free on cpu; eval.num_envs=33 fits")  # 8 GB / 240 MB
    check_evaluation_fits(step_bytes, steps, EvalConfig(episodes=100, num_envs=33), "cpu", free=int(10e9))
    with pytest.raises(ValueError, match="not even one episode at a time fits: fewer aircraft"):
        check_evaluation_fits(step_bytes, steps, eval_config, "cpu", free=int(100e6))
    monkeypatch.setattr(memory, "available_bytes", lambda device="cpu": None)
    check_evaluation_fits(step_bytes, steps, eval_config, "cpu")  # free memory unknown here: nothing refused


def test_a_fleet_that_would_not_fit_is_refused_by_run_py_before_anything_runs(monkeypatch, capsys, tmp_path):
    """300 aircraft with the default evaluation (100 episodes at once) on a machine with 2 GB free."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(memory, "available_bytes", lambda device="cpu": int(2e9))
    assert cli.main([*SMOKE, "algo=greedy", "env.num_agents=300", "eval.num_envs=100", "eval.episodes=100"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("run.py: error: eval.num_envs = 100 is not allowed here"), lines
    fits = int(lines[0].rsplit("eval.num_envs=", 1)[1].split()[0])
    assert 1 <= fits < 100
    assert list(tmp_path.iterdir()) == []


def test_a_replay_that_would_not_fit_is_refused_with_the_size_that_does(monkeypatch, capsys, tmp_path):
    """commnet_ctde replays 50 000 transitions of 7.6 kB at 10 aircraft (380 MB): refused with 300 MB free."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(memory, "available_bytes", lambda device="cpu": int(300e6))
    assert cli.main([*SMOKE, "algo=commnet_ctde"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert (
        len(lines) == 1
        and "train.num_envs = 2 is not allowed here: a training batch of 2 episodes and a replay " in (lines[0])
    )
    fitting = int(lines[0].rsplit("trainer.replay_size=", 1)[1].split()[0])
    assert 0 < fitting < 50_000
    monkeypatch.setattr(memory, "available_bytes", lambda device="cpu": int(300e6))
    assert cli.main([*SMOKE, "algo=commnet_ctde", f"trainer.replay_size={fitting}"], job=lambda prepared: None) == 0


def test_training_counts_every_seed_trained_together():
    env = UAMEnv(EnvConfig(), num_envs=1, seed=0)
    one, ten = _run(["algo=commnet_mappo"]), _run(["algo=commnet_mappo", "seeds=[0,1,2,3,4,5,6,7,8,9]"])
    batch_bytes = memory.ROLLOUT_PEAK * one.train.num_envs * env.num_steps * env_step_bytes(env)
    free = int(3 * batch_bytes / memory.USABLE_SHARE)  # three seeds' batches fit, ten do not
    check_training_fits(env_step_bytes(env), env.num_steps, one, free=free)
    with pytest.raises(ValueError, match=r"a training batch of \d+ episodes would take"):
        check_training_fits(env_step_bytes(env), env.num_steps, ten, free=free)


def test_free_memory_is_read_where_it_can_be(tmp_path, monkeypatch):
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       24000000 kB\nMemAvailable:   12345678 kB\n")
    monkeypatch.setattr(memory, "MEMINFO", meminfo)
    assert memory.available_bytes("cpu") == 12345678 * 1024
    monkeypatch.setattr(memory, "MEMINFO", tmp_path / "absent")
    assert memory.available_bytes("cpu") is None
    if not torch.cuda.is_available():
        assert memory.available_bytes("meta") is None
