"""A seeded rollout of the simulator against a stored reference: any change to what a step computes
(its order of draws, a rule, a rounding past float noise) fails it, so a refactor of the step that
passes keeps every trajectory.

Discrete outputs (action masks, integer and boolean tensors) are hashed and compared exactly. Floats
are compared within a tolerance, not hashed: a CPU's vector width or BLAS may change the last bits
of a float (and a hash of rounded floats then flips wherever a value sits near a rounding edge), but
never a rule's outcome. Each float key is reduced per block of ``BLOCK`` steps to its sum and a
weighted sum (fixed pseudo-random weights in [0.5, 1.5], so a change that moves values between
entries shows too), and both must match the reference to ``RTOL`` of the block's absolute sum.
Counters such as services are integral floats: a change of one in a block moves its sums by far more
than the tolerance.

The references (tests/data/step_reference.json) were taken once when the hash of rounded floats
gave way to this comparison (issue #26: the metro_j30 hash differed between an Intel and an AMD CPU,
through cdist's matrix-product distances, now exact). A deliberate change of the simulator's
behaviour regenerates them with

    python tests/test_step_fingerprint.py

and says so in its commit; a refactor must leave them as they are. tests/test_cpu_independence.py
runs this file again with torch's and MKL's narrowest kernels.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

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
REFERENCE = Path(__file__).parent / "data" / "step_reference.json"
BLOCK = 10  # steps per float summary
RTOL = 1e-5


class Fingerprint:
    """What a rollout produced: one hash of every discrete output, per-block sums of every float."""

    def __init__(self):
        self.digest = hashlib.sha256()
        self.floats: dict[str, list[list[float]]] = {}
        self._block: dict[str, torch.Tensor] = {}
        self._weights: dict[tuple, torch.Tensor] = {}

    def add(self, td, step: int) -> None:
        for key in sorted(td.keys(True, True), key=str):
            value = td.get(key)
            name = str(key)
            if not value.is_floating_point():
                self.digest.update(name.encode())
                self.digest.update(value.contiguous().numpy().tobytes())
                continue
            value = value.double()
            weights = self._weight(value.shape)
            sums = torch.stack([value.sum(), (value * weights).sum(), value.abs().sum()])
            self._block[name] = self._block.get(name, 0) + sums
        if (step + 1) % BLOCK == 0:
            self.close_block()

    def _weight(self, shape) -> torch.Tensor:
        if shape not in self._weights:
            generator = torch.Generator().manual_seed(len(self._weights) + 17)
            self._weights[shape] = 0.5 + torch.rand(shape, generator=generator, dtype=torch.float64)
        return self._weights[shape]

    def close_block(self) -> None:
        for name, sums in self._block.items():
            self.floats.setdefault(name, []).append([float(v) for v in sums])
        self._block = {}

    def as_json(self) -> dict:
        return {"discrete_sha256": self.digest.hexdigest(), "floats": self.floats}


def fingerprint(rules: dict, *, num_envs: int = 3, steps: int = 250, seed: int = 5) -> dict:
    """Every output of a seeded random-valid-action rollout (T = 120: two resets)."""
    env = UAMEnv(EnvConfig(**rules, compile=False), num_envs=num_envs, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    found = Fingerprint()
    td = env.reset()
    found.add(td, -1)
    for step in range(steps):
        td.set(env.action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
        out, td = env.step_and_maybe_reset(td)
        found.add(out, step)
    found.close_block()
    return found.as_json()


def differences(found: dict, expected: dict, *, rtol: float = RTOL) -> list[str]:
    """What differs between two fingerprints, one line each (empty: they match)."""
    problems = []
    if found["discrete_sha256"] != expected["discrete_sha256"]:
        problems.append(f"discrete outputs differ: {found['discrete_sha256']} != {expected['discrete_sha256']}")
    if set(found["floats"]) != set(expected["floats"]):
        problems.append(f"float keys differ: {sorted(set(found['floats']) ^ set(expected['floats']))}")
    for name in sorted(set(found["floats"]) & set(expected["floats"])):
        got, want = found["floats"][name], expected["floats"][name]
        if len(got) != len(want):
            problems.append(f"{name}: {len(got)} blocks, expected {len(want)}")
            continue
        for block, (g, w) in enumerate(zip(got, want)):
            tolerance = rtol * w[2] + 1e-6
            if any(abs(a - b) > tolerance for a, b in zip(g, w)):
                problems.append(f"{name}, steps {block * BLOCK}..{block * BLOCK + BLOCK - 1}: sums {g} != {w}")
                break
    return problems


def test_a_changed_float_or_discrete_output_is_found():
    expected = {"discrete_sha256": "a", "floats": {"x": [[100.0, 120.0, 100.0]]}}
    assert differences(json.loads(json.dumps(expected)), expected) == []
    assert differences({**expected, "floats": {"x": [[100.0, 120.0 + 1e-7, 100.0]]}}, expected) == []
    assert len(differences({**expected, "floats": {"x": [[101.0, 120.0, 100.0]]}}, expected)) == 1
    assert len(differences({**expected, "discrete_sha256": "b"}, expected)) == 1


@pytest.mark.parametrize("name", list(RULES))
def test_a_seeded_rollout_keeps_its_fingerprint(name):
    expected = json.loads(REFERENCE.read_text())[name]
    assert differences(fingerprint(RULES[name]), expected) == []


if __name__ == "__main__":
    REFERENCE.write_text(json.dumps({name: fingerprint(rules) for name, rules in RULES.items()}) + "\n")
    print(f"wrote {REFERENCE}")
