"""One way to load a saved policy (uam_torchrl.policy.load_policy), used by the evaluator, the video
renderer and the study scripts; and the evaluation's per-agent arrays in eval_agents.csv."""

from __future__ import annotations

import json

import pytest
import torch

from uam_torchrl.checkpoint import load_checkpoint
from uam_torchrl.eval_agents import (
    PER_AGENT_KEYS,
    read_agents_csv,
    read_evaluation,
    split_per_agent,
    write_agents_csv,
)
from uam_torchrl.policy import load_policy
from uam_torchrl.rundir import AGENTS_CSV, CHECKPOINTS, METRICS, iteration_file


def _same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_load_policy_gives_the_run_config_and_the_checkpoints_weights(finished_run):
    loaded = load_policy(finished_run)
    assert loaded.state["iteration"] == 4 and loaded.run.algo.name == "commnet_ctde"
    assert _same_weights(loaded.algo.state_dict()["actor"], loaded.state["algo"]["actor"])
    assert loaded.policy is loaded.algo.policy
    second = load_policy(finished_run, iteration=2)
    assert second.state["iteration"] == 2 and second.path == iteration_file(finished_run / CHECKPOINTS, 2)
    expected = load_checkpoint(iteration_file(finished_run / CHECKPOINTS, 2))["algo"]["actor"]
    assert _same_weights(second.algo.state_dict()["actor"], expected)
    assert not _same_weights(second.algo.state_dict()["actor"], loaded.algo.state_dict()["actor"])
    # Overrides as the evaluator takes them: Hydra's command-line form, or a dict merged in.
    assert load_policy(finished_run, overrides=["eval.episodes=3"]).run.eval.episodes == 3
    assert load_policy(finished_run, overrides={"eval": {"seed": 7}}).run.eval.seed == 7


def test_load_policy_refuses_an_iteration_it_cannot_name(finished_run):
    with pytest.raises(ValueError, match="is one file already"):
        load_policy(iteration_file(finished_run / CHECKPOINTS, 2), iteration=2)
    with pytest.raises(ValueError, match="iteration = -1 is not allowed"):
        load_policy(finished_run, iteration=-1)
    with pytest.raises(FileNotFoundError):
        load_policy(finished_run, iteration=3)  # no checkpoint at iteration 3


def test_metrics_json_keeps_summaries_and_eval_agents_csv_the_per_agent_arrays(finished_run):
    metrics = json.loads((finished_run / METRICS).read_text())
    assert not set(PER_AGENT_KEYS) & metrics.keys()
    header, *rows = (finished_run / AGENTS_CSV).read_text().splitlines()
    columns = header.split(",")
    assert len(rows) == 10 and columns[0] == "agent" and "per_agent.services" in columns
    assert "per_agent_std_over_episodes.services" in columns and "energy_kwh_over_time.0" in columns
    whole = read_evaluation(finished_run)
    assert len(whole["per_agent"]["services"]) == 10
    steps = len(whole["energy_kwh_over_time"][0])
    assert len(whole["energy_kwh_over_time"]) == 10 and f"energy_kwh_over_time.{steps - 1}" in columns


def test_the_per_agent_csv_reads_back_exactly(tmp_path):
    summary = {
        "services_per_episode": 3.0,
        "per_agent": {"services": [0.1, 2 / 3, 1e-9], "reward": [-1.5, 0.0, 7.25]},
        "per_agent_std_over_episodes": {"services": [0.0, 0.5, 1 / 7]},
        "energy_kwh_over_time": [[1.0, 0.1 + 0.2], [2.0, 1.9], [3.0, float("inf")]],
    }
    metrics, per_agent = split_per_agent(summary)
    assert metrics == {"services_per_episode": 3.0} and set(per_agent) == set(PER_AGENT_KEYS)
    write_agents_csv(tmp_path / AGENTS_CSV, per_agent)
    assert read_agents_csv(tmp_path / AGENTS_CSV) == per_agent
    (tmp_path / METRICS).write_text(json.dumps(metrics))
    assert read_evaluation(tmp_path) == summary
    (tmp_path / AGENTS_CSV).unlink()  # an evaluation written before the split: metrics.json as it is
    (tmp_path / METRICS).write_text(json.dumps(summary))
    assert read_evaluation(tmp_path) == summary


def test_an_empty_or_foreign_eval_agents_csv_is_refused_by_name(tmp_path):
    path = tmp_path / AGENTS_CSV
    path.write_text("")
    with pytest.raises(ValueError, match=rf"^{path}: not an eval_agents.csv \(empty; expected a header row starting"):
        read_agents_csv(path)
    path.write_text("episode,services\n0,1\n")
    with pytest.raises(ValueError, match=r"not an eval_agents.csv \(its first column is 'episode'"):
        read_agents_csv(path)
    path.write_text("agent,per_agent.services\n0,many\n")
    with pytest.raises(ValueError, match=rf"^{path}: row 2 is not a row of numbers"):
        read_agents_csv(path)
