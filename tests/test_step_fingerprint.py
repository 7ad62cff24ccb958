"""Seeded rollouts of the simulator against stored references: any change to what a step computes
(its order of draws, a rule, a rounding past float noise) fails them, so a refactor of the step that
passes keeps every trajectory.

Each output key is compared on its own. Discrete outputs (action masks, integer and boolean tensors)
are hashed per key and compared exactly. Floats are compared within a tolerance, not hashed: a CPU's
vector width or BLAS may change the last bits of a float (and a hash of rounded floats then flips
wherever a value sits near a rounding edge), but never a rule's outcome. Each float key is reduced
per block of ``BLOCK`` steps to its sum and a weighted sum (pseudo-random weights in [0.5, 1.5], so a
change that moves values between entries shows too), and both must match the reference to ``RTOL`` of
the block's absolute sum. The weights are seeded from the key's name (crc32, the same in every
process), so adding an output changes no stored entry. Counters such as services are integral
floats: a change of one in a block moves its sums by far more than the tolerance.

An output the reference does not hold yet fails the test by name, with every stored key still
compared; ``python tests/test_step_fingerprint.py --add-new`` adds such outputs (and new configs) and
refuses while a stored entry differs. A deliberate change of the simulator's behaviour regenerates
every reference with

    python tests/test_step_fingerprint.py

and says so in its commit; a refactor must leave them as they are. The references were last taken
whole when the weights came to be seeded by key name (issue #45), with the operations config added;
the sums of the older configs kept their values then (issue #26 had replaced the hash of rounded
floats: the metro_j30 hash differed between an Intel and an AMD CPU, through cdist's matrix-product
distances, now exact). tests/test_cpu_independence.py runs this file again with torch's and MKL's
narrowest kernels.
"""

from __future__ import annotations

import hashlib
import json
import sys
import zlib
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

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
    # conf/env/operations.yaml (20 % reserve, charging curve, demand by time of day) with smaller
    # vertiports: 2 stands (10 for the 10 aircraft: every stand taken), 1 FATO and 1 charger per pad,
    # so that random flight meets every capacity rule within the rollout (OPERATIONS_ENGAGED)
    "operations": {
        "reserve": {"soc": 0.2},
        "capacity": {"fatos": 1, "stands": 2, "chargers": 1},
        "battery": {"taper_soc": 0.8},
        "demand": {"profile": "nhts_weekday", "start_hour": 6.0, "start_hour_max": 20.0},
    },
}
# What the operations rollout must show, else its fingerprint would pin rules it never exercises:
# counters (summed over the rollout's steps) above zero, and the reserve never breached.
OPERATIONS_ENGAGED = ("diversions", "emergency_landings", "charger_wait_steps", "fato_waits", "landing_refusals")
OPERATIONS_NEVER = ("reserve_breaches",)
REFERENCE = Path(__file__).parent / "data" / "step_reference.json"
BLOCK = 10  # steps per float summary
RTOL = 1e-5
ADD_NEW = "python tests/test_step_fingerprint.py --add-new adds them and keeps every stored entry"


class Fingerprint:
    """What a rollout produced, per output key: a hash of each discrete one, per-block sums of each float."""

    def __init__(self):
        self.digests: dict[str, object] = {}  # key -> its running sha256
        self.floats: dict[str, list[list[float]]] = {}
        self._block: dict[str, torch.Tensor] = {}
        self._weights: dict[str, torch.Tensor] = {}

    def add(self, td, step: int) -> None:
        for key in td.keys(True, True):
            value = td.get(key)
            name = str(key)
            if not value.is_floating_point():
                digest = self.digests.setdefault(name, hashlib.sha256())
                digest.update(value.contiguous().numpy().tobytes())
                continue
            value = value.double()
            sums = torch.stack([value.sum(), (value * self._weight(name, value.shape)).sum(), value.abs().sum()])
            self._block[name] = self._block.get(name, 0) + sums
        if (step + 1) % BLOCK == 0:
            self.close_block()

    def _weight(self, name: str, shape) -> torch.Tensor:
        """Weights in [0.5, 1.5] drawn from a seed of the key's name alone (crc32, unlike Python's
        salted hash() the same in every process): no other key, and no order of keys, moves them."""
        if name not in self._weights:
            generator = torch.Generator().manual_seed(zlib.crc32(name.encode()))
            self._weights[name] = 0.5 + torch.rand(shape, generator=generator, dtype=torch.float64)
        return self._weights[name]

    def close_block(self) -> None:
        for name, sums in self._block.items():
            self.floats.setdefault(name, []).append([float(v) for v in sums])
        self._block = {}

    def as_json(self) -> dict:
        digests = {name: digest.hexdigest() for name, digest in sorted(self.digests.items())}
        return {"discrete_sha256": digests, "floats": dict(sorted(self.floats.items()))}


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
    """How the outputs the reference ``expected`` holds differ in ``found``, one line each (empty:
    every stored output unchanged). Outputs only ``found`` has are :func:`new_outputs`."""
    problems = []
    digests = found["discrete_sha256"]
    for name, want in sorted(expected["discrete_sha256"].items()):
        if name not in digests:
            problems.append(f"{name}: in the reference, no longer output")
        elif digests[name] != want:
            problems.append(f"{name}: discrete outputs differ: {digests[name]} != {want}")
    for name, want in sorted(expected["floats"].items()):
        got = found["floats"].get(name)
        if got is None:
            problems.append(f"{name}: in the reference, no longer output (or no longer a float)")
            continue
        if len(got) != len(want):
            problems.append(f"{name}: {len(got)} blocks, expected {len(want)}")
            continue
        for block, (g, w) in enumerate(zip(got, want)):
            tolerance = rtol * w[2] + 1e-6
            if any(abs(a - b) > tolerance for a, b in zip(g, w)):
                problems.append(f"{name}, steps {block * BLOCK}..{block * BLOCK + BLOCK - 1}: sums {g} != {w}")
                break
    return problems


def new_outputs(found: dict, expected: dict) -> list[str]:
    """The output keys ``found`` holds that the reference ``expected`` does not."""
    return sorted(
        (found["discrete_sha256"].keys() - expected["discrete_sha256"].keys())
        | (found["floats"].keys() - expected["floats"].keys())
    )


def rollout_totals(found: dict, counter: str) -> float:
    """The agents' ``counter`` summed over a fingerprint's steps (as each step's output holds it)."""
    return sum(block[0] for block in found["floats"][str(("next", "agents", "info", counter))])


def test_a_changed_float_or_discrete_output_is_found():
    expected = {"discrete_sha256": {"m": "a"}, "floats": {"x": [[100.0, 120.0, 100.0]]}}
    assert differences(json.loads(json.dumps(expected)), expected) == []
    assert differences({**expected, "floats": {"x": [[100.0, 120.0 + 1e-7, 100.0]]}}, expected) == []
    assert len(differences({**expected, "floats": {"x": [[101.0, 120.0, 100.0]]}}, expected)) == 1
    assert len(differences({**expected, "discrete_sha256": {"m": "b"}}, expected)) == 1
    assert [line.split(":")[0] for line in differences({**expected, "floats": {}}, expected)] == ["x"]


def test_an_added_output_leaves_every_stored_entry_valid():
    """A new key, float or discrete, in front of the others in key order and of a shape of its own:
    the stored keys' hashes and sums come out as before (weights seeded by key order or shape would
    move them), and the new keys are named as new, not as changes."""
    energy, pad = torch.linspace(0.0, 5.0, 6).reshape(2, 3), torch.arange(2)
    stored = TensorDict({"energy": energy, "pad": pad}, [2])
    charge = torch.rand(2, 5, generator=torch.Generator().manual_seed(0))
    added = TensorDict({"0_charge": charge, "0_mask": torch.tensor([True, False]), "energy": energy, "pad": pad}, [2])
    before, after = Fingerprint(), Fingerprint()
    before.add(stored, BLOCK - 1)
    after.add(added, BLOCK - 1)
    assert differences(after.as_json(), before.as_json(), rtol=0.0) == []
    assert new_outputs(after.as_json(), before.as_json()) == ["0_charge", "0_mask"]
    assert new_outputs(before.as_json(), after.as_json()) == []


@pytest.mark.parametrize("name", list(RULES))
def test_a_seeded_rollout_keeps_its_fingerprint(name):
    reference = json.loads(REFERENCE.read_text())
    assert name in reference, f"no reference for config {name!r} yet: {ADD_NEW}"
    found = fingerprint(RULES[name])
    if name == "operations":  # first, as the clearer message: a rule its fingerprint pins is no longer met
        totals = {counter: rollout_totals(found, counter) for counter in OPERATIONS_ENGAGED + OPERATIONS_NEVER}
        assert all(totals[counter] > 0 for counter in OPERATIONS_ENGAGED), totals
        assert all(totals[counter] == 0 for counter in OPERATIONS_NEVER), totals
    assert differences(found, reference[name]) == []
    assert new_outputs(found, reference[name]) == [], f"outputs not in the reference yet: {ADD_NEW}"


def regenerate(*, add_new_only: bool) -> str:
    """Write the references: all of them anew, or (``add_new_only``) only the configs and outputs
    they lack, refusing while a stored entry differs."""
    reference = json.loads(REFERENCE.read_text()) if add_new_only else {}
    for name, rules in RULES.items():
        found = fingerprint(rules)
        stored = reference.setdefault(name, found)
        changed = differences(found, stored)
        if changed:
            raise SystemExit(f"{name}: stored outputs changed, not written:\n  " + "\n  ".join(changed))
        for section in ("discrete_sha256", "floats"):
            stored[section] = dict(sorted({**found[section], **stored[section]}.items()))
    REFERENCE.write_text(json.dumps(reference) + "\n")
    return f"{'added new outputs to' if add_new_only else 'wrote'} {REFERENCE}"


if __name__ == "__main__":
    if sys.argv[1:] not in ([], ["--add-new"]):
        raise SystemExit("usage: python tests/test_step_fingerprint.py [--add-new]")
    print(regenerate(add_new_only=sys.argv[1:] == ["--add-new"]))
