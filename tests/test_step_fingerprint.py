"""A seeded rollout of the simulator, fingerprinted: any change to what a step computes (its order of
draws, a rule, a rounding) changes the fingerprint, so a refactor of the step that keeps it keeps
every trajectory.

The fingerprints below were taken from the step before it was split into named phases (issue #11);
they hash every integer and boolean output exactly and every float rounded to 1e-3, over two resets
of each sub-environment. A deliberate change of the simulator's behaviour regenerates them with

    python tests/test_step_fingerprint.py

and says so in its commit; a refactor must leave them as they are.
"""

from __future__ import annotations

import hashlib

import pytest
import torch

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.config import SPEC_V1_RULES

RULES = {
    "default": {},
    # SPEC's first rules (lost at 0 kWh, hover, the paper's reward), FOMDP, k nearest, a visit limit
    "spec_v1_fomdp_nearest": {
        **SPEC_V1_RULES,
        "obs_mode": "fomdp",
        "observation": {"nearest_aircraft": 4, "nearest_vertiports": 3},
        "reward": {**SPEC_V1_RULES["reward"], "vertiport_visit_limit": 2},
    },
    # the 28-site metro map with 30 aircraft, round-robin start pads, k-nearest in POMDP
    "metro_j30": {
        "map_file": "dfw_metro",
        "num_agents": 30,
        "initial_pads": "round_robin",
        "observation": {"nearest_aircraft": 8},
    },
}
FINGERPRINTS = {
    "default": "7fb43d6090847e6b8f44e2044bc727f6fa42ff5e1a0ec7c0b47ef97b2379cc37",
    "spec_v1_fomdp_nearest": "15eb8933e702f0646f1c37856a07bbea8337b912bbe85086102f083f95c00d8d",
    "metro_j30": "1eda4b01d5456ee0176bd07478bd5b978dbad0a9d6e8314759e61ab92f870531",
}


def fingerprint(rules: dict, *, num_envs: int = 3, steps: int = 250, seed: int = 5) -> str:
    """sha256 over every output of a seeded random-valid-action rollout (T = 120: two resets)."""
    env = UAMEnv(EnvConfig(**rules, compile=False), num_envs=num_envs, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    digest = hashlib.sha256()

    def add(td) -> None:
        for key in sorted(td.keys(True, True), key=str):
            value = td.get(key)
            if value.is_floating_point():
                value = torch.round(value.double() * 1000).long()
            digest.update(str(key).encode())
            digest.update(value.contiguous().numpy().tobytes())

    td = env.reset()
    add(td)
    for _ in range(steps):
        td.set(env.action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
        out, td = env.step_and_maybe_reset(td)
        add(out)
    return digest.hexdigest()


@pytest.mark.parametrize("name", list(RULES))
def test_a_seeded_rollout_keeps_its_fingerprint(name):
    assert fingerprint(RULES[name]) == FINGERPRINTS[name]


if __name__ == "__main__":
    for name, rules in RULES.items():
        print(f'    "{name}": "{fingerprint(rules)}",')
