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
