"""The default simulator reproduces the paper's Monte Carlo row (docs/environment.md §12)."""

import sys
from pathlib import Path

import pytest
import yaml

from uam_torchrl.env import EnvConfig
from uam_torchrl.env.config import SPEC_V1_RULES, env_config_from_mapping

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "experiments" / "scripts"))
from calibrate_monte_carlo import PAPER, misfit, monte_carlo_metrics  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"
EPISODES = 200  # fewer than the calibration's 3 × 100, so the tolerance is the issue's, not tighter


def test_default_rules_reproduce_the_papers_monte_carlo_row():
    metrics = monte_carlo_metrics(EnvConfig(), seed=0, episodes=EPISODES)
    for name in PAPER:
        assert misfit(name, metrics[name]) <= 1.0, (name, metrics[name], PAPER[name])
    assert metrics["aircraft_lost_per_episode"] == 0.0


# Hover in the air is not among them: with it allowed Monte Carlo still fits (docs/environment.md §12).
@pytest.mark.slow
@pytest.mark.parametrize("rule", ["depletion", "land_at_departure", "landing_radius_m"])
def test_each_first_rule_alone_breaks_the_calibration(rule):
    """A broken rule fails the check: the calibration is not loose enough to pass anything."""
    config = EnvConfig(**{rule: SPEC_V1_RULES[rule]})
    metrics = monte_carlo_metrics(config, seed=0, episodes=EPISODES)
    assert max(misfit(name, metrics[name]) for name in PAPER) > 1.0


def test_spec_v1_preset_is_the_first_rules():
    group = yaml.safe_load((CONF / "env" / "spec_v1.yaml").read_text())
    group.pop("defaults")
    assert group == SPEC_V1_RULES
    base = yaml.safe_load((CONF / "env" / "dallas.yaml").read_text())
    assert env_config_from_mapping({**base, **group}) == EnvConfig(**SPEC_V1_RULES)
