"""Runs saved before the trainer / actor / critic groups (one flat ``algo`` node) read as the runs
they were, and old command-line keys land where they went. The fixture is each preset's ``algo``
node as the code at bdd82f8 saved it (composed by that code)."""

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from uam_torchrl.config import register_configs, to_run_config
from uam_torchrl.legacy import is_legacy, upgrade_config, upgrade_overrides

ROOT = Path(__file__).resolve().parents[1]
OLD = json.loads((ROOT / "tests" / "data" / "legacy_algo_configs.json").read_text())
register_configs()


def _today(algo: str):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return to_run_config(compose("config", overrides=[f"algo={algo}"]))


@pytest.mark.parametrize("algo", sorted(OLD))
def test_an_old_saved_config_is_the_same_algorithm_today(algo):
    today = _today(algo)
    env = {"shaping": "paper"} if algo == "commnet_ctde_literal" else {}
    old = {"algo": OLD[algo], "env": {"reward": env}, "label": today.label}
    assert is_legacy(old) and not is_legacy(upgrade_config(old))
    upgraded = to_run_config(old)
    assert upgraded.algo.name == today.algo.name
    if getattr(today.trainer, "updates_per_episode", 0) is None:  # J: the old config saved it resolved
        assert upgraded.trainer.updates_per_episode == today.env.num_agents
        upgraded.trainer.updates_per_episode = None
    assert upgraded.components == today.components


def test_old_command_line_keys_are_rewritten_and_said(capsys):
    import sys

    argv = ["algo=dqn", "algo.lr_actor=3e-4", "algo.hidden=128", "algo.critic_hidden=64", "+algo.gamma=0.9"]
    assert upgrade_overrides(argv, warn=sys.stderr) == [
        "algo=dqn",
        "trainer.lr_actor=3e-4",
        "actor.hidden=128",
        "critic.hidden=64",
        "+trainer.gamma=0.9",
    ]
    notes = capsys.readouterr().err.splitlines()
    assert notes[0] == "note: algo.lr_actor=3e-4 is now trainer.lr_actor=3e-4" and len(notes) == 4
    assert upgrade_overrides(["algo.actor=q_network"], warn=None) == ["actor=mlp", "actor.share_params=false"]
    # Not an old key, and today's keys: untouched (composition names a typo).
    assert upgrade_overrides(["algo.lr_actr=1", "algo.name=mine", "trainer.gamma=0.5"], warn=None) == [
        "algo.lr_actr=1",
        "algo.name=mine",
        "trainer.gamma=0.5",
    ]


def test_an_old_td_config_whose_schedule_has_no_counterpart_is_refused():
    old = dict(OLD["commnet_ctde"], updates_per_episode=None)
    with pytest.raises(ValueError, match="algo.replay = true and algo.updates_per_episode = null"):
        upgrade_config({"algo": old})
