"""Imitation before RL (train.imitate=<rule>, uam_torchrl/imitation.py): the actor learns the rule's
actions, the critic its returns, the phase writes its log and evaluation, leaves a run without it
unchanged, imitates alike alone and among seeds, and refuses what it cannot do."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from conftest import FOUR_ITERATIONS, train_log_without_timing

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.cli import compose_config, composed_run
from uam_torchrl.env import UAMEnv
from uam_torchrl.imitation import _agreement, _labelled, discounted_returns, imitate
from uam_torchrl.rundir import IMITATION_DIR, IMITATION_LOG, METRICS, seed_dir
from uam_torchrl.train import train

TINY = [o for o in FOUR_ITERATIONS if not o.startswith("algo=")]
IMITATE = ["train.imitate=greedy_local", "train.imitation.rounds=2", "train.imitation.updates=40"]


def _run(*overrides: str):
    cfg = compose_config([*TINY, *overrides])
    return composed_run(cfg)


def _rows(path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_discounted_returns_sum_each_episode_backwards():
    reward = torch.tensor([1.0, 0.0, 2.0]).reshape(1, 3, 1, 1)
    returns = discounted_returns(reward, 0.5)
    assert returns.flatten().tolist() == [1.0 + 0.25 * 2.0, 1.0, 2.0]


@pytest.mark.slow
def test_the_actor_learns_the_rules_actions(tmp_path):
    """Agreement with the rule on its own states rises well above the untrained actor's; the log has a
    row per round (round 0 the rule acts), and the imitated policy's evaluation is written apart."""
    run = _run("algo=commnet_mappo", *IMITATE, "train.imitation.updates=100")
    env = UAMEnv(run.env, num_envs=run.train.num_envs, seed=run.seed)
    torch.manual_seed(0)
    algo = build_algorithm(run, env)
    teacher = fixed_policy("greedy_local", env)
    with torch.no_grad():
        rollout = env.rollout(env.num_steps, policy=teacher, break_when_any_done=False)
    keys = [*algo.policy.module[0].in_keys, *teacher.in_keys, *algo.critic.in_keys]
    states = _labelled(rollout, teacher, sorted(set(keys), key=str), run)
    before = _agreement(states, algo.policy.module[0])
    rows = imitate(algo, run, tmp_path)
    assert _agreement(states, algo.policy.module[0]) > max(0.6, before + 0.3)
    assert [row["acting"] for row in rows] == ["greedy_local", "learner"]
    assert [int(r["transitions"]) for r in _rows(tmp_path / IMITATION_LOG)] == [240, 480]
    metrics = json.loads((tmp_path / IMITATION_DIR / METRICS).read_text())
    assert metrics["imitated"] == "greedy_local" and metrics["episodes"] == run.eval.episodes


@pytest.mark.slow
def test_a_seed_among_others_imitates_as_alone_then_trains(tmp_path):
    """Each seed of a run of seeds imitates on its own env in its own stream: its log equals that
        seed's single run's. Then RL trains on (every iteration logged, the evaluation written), and the
    report finds the seeds' runs, not their imitation/ evaluations."""
    imitate_briefly = [*IMITATE, "train.imitation.rounds=1", "train.imitation.updates=10"]
    train(_run("algo=commnet_mappo", *imitate_briefly, "seeds=[0,1]"), tmp_path / "together")
    train(
        _run("algo=commnet_mappo", *imitate_briefly, "seed=1", "train.episodes=0"), tmp_path / "alone"
    )  # imitation alone
    together = seed_dir(tmp_path / "together", 1)
    assert _rows(together / IMITATION_LOG) == _rows(tmp_path / "alone" / IMITATION_LOG)
    assert len(_rows(together / "train_log.csv")) == 4 and (together / METRICS).exists()
    assert (together / IMITATION_DIR / METRICS).exists()
    from uam_torchrl.report.runs import discover  # the report reads imitation/ as part of its seed, not a run

    runs, failed = discover(tmp_path / "together")
    assert sorted(r.name for r in runs) == ["seed_0", "seed_1"] and not failed
    assert runs[1].imitation["imitated"] == "greedy_local"


def test_a_seed_whose_imitation_raises_stops_alone(tmp_path, monkeypatch):
    """In a run of seeds, seed 1's imitation raising stops seed 1 with its error.txt; seed 0
    imitates, trains and evaluates exactly as beside a healthy seed 1, and the run names seed 1."""
    from uam_torchrl import imitation
    from uam_torchrl.rundir import ERROR, is_finished

    imitate_briefly = [*IMITATE, "train.imitation.rounds=1", "train.imitation.updates=10"]
    train(_run("algo=commnet_ctde", *imitate_briefly, "seeds=[0,1]"), tmp_path / "healthy")
    real = imitation.imitate

    def failing(algo, run, run_dir, device):
        if run.seed == 1:
            raise ValueError("a broken teacher")
        return real(algo, run, run_dir, device)

    monkeypatch.setattr(imitation, "imitate", failing)
    with pytest.raises(RuntimeError, match=r"seeds \[1\] did not finish"):
        train(_run("algo=commnet_ctde", *imitate_briefly, "seeds=[0,1]"), tmp_path / "broken")
    error = (seed_dir(tmp_path / "broken", 1) / ERROR).read_text()
    assert "seed 1 stopped at iteration 0: its imitation raised" in error and "a broken teacher" in error
    assert not is_finished(seed_dir(tmp_path / "broken", 1))
    healthy, broken = seed_dir(tmp_path / "healthy", 0), seed_dir(tmp_path / "broken", 0)
    assert train_log_without_timing(broken) == train_log_without_timing(healthy)
    assert _rows(broken / IMITATION_LOG) == _rows(healthy / IMITATION_LOG)
    assert (
        json.loads((broken / METRICS).read_text())["services_per_episode"]
        == json.loads((healthy / METRICS).read_text())["services_per_episode"]
    )


def test_a_run_without_it_writes_none_of_it(finished_run):
    assert not (finished_run / IMITATION_LOG).exists() and not (finished_run / IMITATION_DIR).exists()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["algo=commnet_mappo", "train.imitate=random"],
            r"train.imitate = 'random' is not allowed; expected one of \('greedy', 'greedy_local'\)",
        ),
        (
            ["algo=dqn", "train.imitate=greedy_local"],
            r"train.imitate = 'greedy_local' is not allowed with trainer = 'dqn'",
        ),
        (["algo=monte_carlo", "train.imitate=greedy"], r"is not allowed with trainer = 'none'"),
        (["algo=dnn", "train.imitation.rounds=0"], r"train.imitation.rounds = 0 is not allowed"),
        (
            ["algo=dnn", "train.imitate=greedy_local", "env.observation.nearest_vertiports=3"],
            r"train.imitate = 'greedy_local' is not allowed with env.observation.nearest_vertiports = 3: .*expected",
        ),
    ],
)
def test_refusals_name_the_bad_value(overrides, message):
    with pytest.raises(ValueError, match=message):
        _run(*overrides).validate()


def test_the_report_sets_imitation_alone_beside_rl(tmp_path):
    """Table 8: the runs that imitated a rule, their services after imitation alone (imitation/) and
    after RL; no table when no run imitated."""
    from uam_torchrl.report.runs import Run, Setting
    from uam_torchrl.report.tables import imitation_table

    runs = []
    for seed, (alone, after) in enumerate([(70.0, 80.0), (72.0, 84.0)]):
        path = tmp_path / f"seed_{seed}"
        (path / IMITATION_DIR).mkdir(parents=True)
        (path / IMITATION_DIR / METRICS).write_text(
            json.dumps({"services_per_episode": alone, "imitated": "greedy_local"})
        )
        metrics = {"algo": "commnet_mappo", "obs": "pomdp", "seed": seed, "services_per_episode": after}
        runs.append(Run(path, path.name, metrics))
    table = imitation_table({("commnet_mappo", "pomdp"): Setting("commnet_mappo", "pomdp", runs)})
    (row,) = table.rows
    assert row[2] == "greedy_local" and row[3].startswith("71.00") and row[4].startswith("82.00") and row[5] == "2"
    plain = Run(tmp_path / "plain", "plain", {"algo": "dnn", "obs": "pomdp", "seed": 0, "services_per_episode": 1.0})
    assert imitation_table({("dnn", "pomdp"): Setting("dnn", "pomdp", [plain])}) is None


def _kickstarted(algo_name: str, weight: float = 0.5):
    """A tiny run's env and algorithm with kickstarting set, and one labelled collected batch."""
    from uam_torchrl.imitation import Kickstart

    run = _run(
        f"algo={algo_name}", *IMITATE, f"train.imitation.kickstart={weight}", "train.imitation.kickstart_iterations=4"
    )
    env = UAMEnv(run.env, num_envs=run.train.num_envs, seed=run.seed)
    torch.manual_seed(0)
    algo = build_algorithm(run, env)
    kickstart = Kickstart.of(run, env)
    algo.set_kickstart(kickstart)
    with torch.no_grad():
        batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    return run, env, algo, kickstart, batch


def _teacher_ce(algo, batch) -> torch.Tensor:
    """The kickstarting term computed apart: masked log-softmax of the actor's logits at the rule's
    action, averaged over the pairs where the mask allows it."""
    from uam_torchrl.algorithms.base import TEACHER_ACTION_KEY, TEACHER_VALID_KEY
    from uam_torchrl.imitation import _masked_log_probs

    log_probs = _masked_log_probs(algo.policy.module[0], batch)
    chosen = log_probs.gather(-1, batch[TEACHER_ACTION_KEY][..., None])[..., 0]
    valid = batch[TEACHER_VALID_KEY]
    return -(chosen * valid).sum() / valid.sum()


def test_kickstart_weight_falls_linearly_to_zero_and_stays():
    from uam_torchrl.imitation import Kickstart

    kickstart = Kickstart.__new__(Kickstart)
    kickstart.initial_weight, kickstart.iterations = 0.8, 4
    assert [kickstart.at(i) for i in (1, 2, 3, 4, 5, 9)] == pytest.approx([0.8, 0.6, 0.4, 0.2, 0.0, 0.0])
    assert kickstart.weight == 0.0


def test_kickstart_labels_a_batch_with_the_rules_actions():
    from uam_torchrl.algorithms.base import TEACHER_ACTION_KEY, TEACHER_VALID_KEY

    run, env, algo, kickstart, batch = _kickstarted("commnet_mappo")
    labelled = algo.prepare(batch.clone())
    with torch.no_grad():
        expected = fixed_policy("greedy_local", env)(batch.clone())[env.action_key]
    assert torch.equal(labelled[TEACHER_ACTION_KEY], expected)
    mask = batch["agents", "action_mask"]
    assert torch.equal(labelled[TEACHER_VALID_KEY], mask.gather(-1, expected[..., None])[..., 0])
    assert labelled[TEACHER_VALID_KEY].float().mean() > 0.9  # the rule acts within the mask


@pytest.mark.parametrize("algo_name", ["commnet_mappo", "commnet_ctde"])
def test_kickstart_adds_its_weight_times_the_rules_cross_entropy(algo_name):
    """PPO (through ClipPPOLoss's own distribution) and the TD learner (its plain-tensor losses) add
    weight × the cross-entropy computed apart; the other losses are those without kickstarting."""
    run, env, algo, kickstart, batch = _kickstarted(algo_name)
    kickstart.at(2)  # 0.5 · (1 − 1/4)
    sample = algo.prepare(batch.clone()).reshape(-1)[:32]
    if algo_name == "commnet_mappo":
        with torch.no_grad():
            algo.loss.value_estimator(sample, params=algo.loss.critic_network_params, target_params=None)
        losses = algo.loss(sample)
        plain_kickstart, algo.loss.kickstart = algo.loss.kickstart, None
        plain = algo.loss(sample)
        algo.loss.kickstart = plain_kickstart
    else:
        losses = algo.losses(sample)
        plain_kickstart, algo.kickstart = algo.kickstart, None
        plain = algo.losses(sample)
        algo.kickstart = plain_kickstart
    expected = _teacher_ce(algo, sample)
    assert losses["teacher_ce"].item() == pytest.approx(expected.item(), rel=1e-5)
    assert losses["loss_imitation"].item() == pytest.approx(0.375 * expected.item(), rel=1e-5)
    assert "loss_imitation" not in plain.keys()
    for name in ("loss_objective", "loss_critic"):
        torch.testing.assert_close(losses[name], plain[name])
    # Its gradient reaches the actor and lowers the cross-entropy.
    algo.actor_optimizer.zero_grad()
    losses["loss_imitation"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in algo.policy.parameters())


@pytest.mark.slow
@pytest.mark.parametrize("algo_name", ["commnet_mappo", "commnet_ctde"])
def test_a_kickstarted_run_logs_the_falling_weight_and_the_cross_entropy(tmp_path, algo_name):
    run = _run(
        f"algo={algo_name}",
        *IMITATE,
        "train.imitation.rounds=1",
        "train.imitation.updates=10",
        "train.imitation.kickstart=1.0",
        "train.imitation.kickstart_iterations=2",
    )
    train(run, tmp_path)
    rows = _rows(tmp_path / "train_log.csv")
    assert [float(r["kickstart_weight"]) for r in rows] == [1.0, 0.5, 0.0, 0.0]
    assert all(float(r["teacher_ce"]) > 0 for r in rows)
    assert (tmp_path / METRICS).exists()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["algo=commnet_mappo", "train.imitation.kickstart=0.5"],
            r"train.imitation.kickstart = 0.5 is not allowed with train.imitate = null",
        ),
        (
            ["algo=commnet_mappo", *IMITATE, "train.imitation.kickstart=-1"],
            r"train.imitation.kickstart = -1.0 is not allowed; expected a finite number >= 0",
        ),
        (
            ["algo=commnet_mappo", *IMITATE, "train.imitation.kickstart_iterations=0"],
            r"train.imitation.kickstart_iterations = 0 is not allowed",
        ),
    ],
)
def test_kickstart_refusals_name_the_bad_value(overrides, message):
    with pytest.raises(ValueError, match=message):
        _run(*overrides).validate()
