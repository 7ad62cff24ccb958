"""The soak (bench/soak.py) at 10^5 agent-steps, and proof that its checks can fail: each planted fault
is named by the invariant it breaks, the operations rules' (vertiport capacity, energy reserve) too,
in an emitted tensordict and in the simulator's own rules under a soak."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from uam_torchrl.env import EnvConfig, UAMEnv, capacity
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.config import CapacityConfig, ReserveConfig
from uam_torchrl.env.energy import BatteryParams
from uam_torchrl.env.invariants import InvariantChecker

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from soak import soak  # noqa: E402


@pytest.mark.slow
def test_a_short_soak_breaks_no_invariant(tmp_path):
    out = tmp_path / "soak.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "soak.py"), "--agent-steps", "100000", "--seed", "3", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = json.loads(out.read_text())
    assert report["agent_steps"] >= 100_000 and report["violation_count"] == 0, report["violations"]
    assert report["configs"] >= 2 and report["refused_inputs"] > 0 and report["resets"] > report["configs"]
    assert f"{report['agent_steps']:,} agent-steps" in done.stdout and "0 invariant violations" in done.stdout


def _four_random_steps(env: UAMEnv):
    """(the env, the input of its fourth random step, that step's output)."""
    td = env.reset()
    generator = torch.Generator().manual_seed(0)
    for _ in range(4):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        out = env.step(td)
        before, td = td, out["next"].exclude(("agents", "reward"))
    return env, before, out["next"]


def _stepped(obs_mode: str = "pomdp"):
    return _four_random_steps(UAMEnv(EnvConfig(obs_mode=obs_mode, episode_length_s=300.0), num_envs=3, seed=0))


def _break(td, key, change):
    td = td.clone()
    td.set(key, change(td.get(key).clone()))
    return td


def _set_first(value):
    def change(x):
        x.view(-1)[0] = value
        return x

    return change


FAULTS = [
    (("agents", "info", "energy_kwh"), lambda x: x + 1_000.0, "energy in [0, capacity]"),
    (("agents", "info", "energy_kwh"), _set_first(float("nan")), "finite:agents.info.energy_kwh"),
    (("agents", "action_mask"), lambda x: x & False, "every action mask row has a valid action"),
    (("agents", "info", "position_m"), lambda x: x + torch.tensor([0.0, 0.0, 1.0]), "z is 0 (on a pad) or cruise"),
    (("agents", "info", "position_m"), lambda x: x * 100.0, "x, y inside the area"),
    (("info", "passengers_served"), lambda x: x + 1, "passenger conservation"),
    (("info", "passengers_waiting"), lambda x: x + 10_000, "waiting <= queue capacity x vertiports"),
    (("agents", "info", "landings_incl_start"), lambda x: x + 1, "landings_incl_start = landings + 1"),
    (("agents", "info", "lost"), lambda x: x + 1, "no aircraft lost with depletion = none"),
    (("agents", "observation"), lambda x: x * 0 + 3.0, "observation within observation_bounds()"),
    (("state",), lambda x: x * 0 - 5.0, "state within state_bounds()"),
    (("done",), lambda x: ~x, "done exactly when no time is left"),
    (("truncated",), lambda x: x | True, "truncated is always False"),
]


@pytest.mark.parametrize("key,change,name", FAULTS, ids=[f[2][:40] for f in FAULTS])
def test_each_planted_fault_is_named(key, change, name):
    env, before, after = _stepped()
    check = InvariantChecker(env)
    assert check.transition(before, after) == []
    key = key[0] if len(key) == 1 else key
    failed = check.transition(before, _break(after, key, change))
    assert any(f.startswith(name) for f in failed), failed


def _operations() -> EnvConfig:
    """A 20 % reserve, small vertiports (1 FATO, 2 stands, 1 charger: 10 stands for 10 aircraft) and
    half-full batteries, so that in 20 steps aircraft reach the reserve and queue for the pads."""
    return EnvConfig(
        reserve=ReserveConfig(soc=0.2),
        capacity=CapacityConfig(fatos=1, stands=2, chargers=1),
        battery=BatteryParams(initial_soc=0.5),
        episode_length_s=600.0,
    )


def _stepped_operations():
    env, before, after = _four_random_steps(UAMEnv(_operations(), num_envs=3, seed=0))
    airborne = after["agents", "info", "position_m"][..., 2] > 0
    assert airborne.any() and (env.pad >= 0).any()  # the faults below need both
    return env, before, after


def _all_on_pad_zero(env, td):
    env.pad = torch.where(env.pad >= 0, 0, env.pad)  # every grounded aircraft on pad 0's 2 stands
    return td


def _busy(resource: str):
    def plant(env, td):
        env.step_use[resource] = env.step_use[resource] + 5  # 5 more take-offs + landings, or chargers
        return td

    return plant


def _airborne_below_reserve(env, td):
    airborne = td["agents", "info", "position_m"][..., 2] > 0
    return _break(td, ("agents", "info", "energy_kwh"), lambda e: torch.where(airborne, env.reserve_kwh / 2, e))


def _breach_counted(env, td):
    return _break(td, ("agents", "info", "reserve_breaches"), lambda x: x + 1)


# The capacity checks read the env's own state (what the tensordict just emitted came from), so
# their faults are planted there; the reserve's in the tensordict.
OPERATIONS_FAULTS = [
    (_all_on_pad_zero, "no vertiport over its stands (emergencies aside)"),
    (_busy("fato"), "no vertiport over its FATOs in a step (emergencies aside)"),
    (_busy("charging"), "no vertiport over its chargers"),
    (_airborne_below_reserve, "no aircraft in the air below the energy reserve"),
    (_breach_counted, "no reserve breach counted"),
]


@pytest.mark.parametrize("plant,name", OPERATIONS_FAULTS, ids=[f[1][:40] for f in OPERATIONS_FAULTS])
def test_each_planted_operations_fault_is_named(plant, name):
    env, before, after = _stepped_operations()
    check = InvariantChecker(env)
    assert check.transition(before, after) == []
    failed = check.transition(before, plant(env, after.clone()))
    assert any(f.startswith(name) for f in failed), failed


def test_transition_faults_are_named():
    env, before, after = _stepped()
    check = InvariantChecker(env)
    shrunk = _break(after, ("agents", "info", "services"), lambda x: x - 1)
    assert "services never decreases in an episode" in check.transition(before, shrunk)
    slot = env.obs_layout["time_left"]

    def stall(obs):
        obs[..., slot] = before["agents", "observation"][..., slot]
        return obs

    assert "time left falls by 1/T a step" in check.transition(before, _break(after, ("agents", "observation"), stall))


def test_pomdp_distances_are_checked():
    env, before, after = _stepped("pomdp")
    check = InvariantChecker(env)
    slot = env.obs_layout["vertiport_distance"]

    def reveal(obs):
        obs[..., slot] = obs[..., slot].abs()  # a hidden pad (-1) read as 1: seen beyond D_th
        return obs

    failed = check.observation(_break(after, ("agents", "observation"), reveal))
    assert any(f.startswith("vertiport_distance:") for f in failed), failed


def test_a_partial_reset_that_touches_the_others_is_caught():
    env, _, after = _stepped()
    check = InvariantChecker(env)
    given = after.exclude(("agents", "reward"))
    reset = torch.tensor([True, False, False])
    given.set("_reset", reset[:, None])
    out = env.reset(given.clone())
    assert check.partial_reset(given, reset, out) == []
    tampered = _break(out, ("agents", "info", "energy_used_kwh"), lambda x: x * 0)
    assert any("keeps the others'" in f for f in check.partial_reset(given, reset, tampered))
    stale = _break(out, ("agents", "info", "services"), lambda x: x + 1)
    assert "reset zeroes services" in check.partial_reset(given, reset, stale)


def test_the_soak_reports_a_fault_planted_in_the_simulator(monkeypatch):
    original = UAMEnv._step

    def leaky(self, tensordict):
        out = original(self, tensordict)
        out["info", "passengers_arrived"] = out["info", "passengers_arrived"] + 1  # a passenger from nowhere
        return out

    monkeypatch.setattr(UAMEnv, "_step", leaky)
    report = soak(5_000, seed=1, log=lambda *_: None)
    assert report["violations"].get("passenger conservation", 0) > 0
    assert report["violation_count"] >= report["violations"]["passenger conservation"]


def _operations_configs(rng, directory, index):
    return _operations()


def _no_diversion(self, nearest_m):
    return torch.zeros_like(self.diverted)


def _admit_everyone(action, *args):
    nobody = torch.zeros_like(action, dtype=torch.bool)
    return {"emergency": nobody, "refused_landing": nobody, "waits": nobody}


# (where, the rule replaced by a broken one, the invariant it breaks): each soak holds the operations
# rules on (_operations), so a broken rule meets aircraft that need it at once: 1 500 agent-steps (one
# config) showed every one 11 to 146 times under each of soak seeds 0..4, and the control none.
SIMULATOR_FAULTS = [
    ((capacity, "allocate_chargers"), lambda wants, *_: wants, "no vertiport over its chargers"),
    ((capacity, "share_fatos"), _admit_everyone, "no vertiport over its FATOs in a step (emergencies aside)"),
    ((capacity, "placed_on_stands"), lambda pads, stands: pads, "no vertiport over its stands (emergencies aside)"),
    ((UAMEnv, "_diversion"), _no_diversion, "no aircraft in the air below the energy reserve"),
]


def test_an_operations_soak_without_a_fault_breaks_no_invariant():
    """The control of the next test: its soak, unbroken, reports nothing."""
    report = soak(1_500, seed=0, log=lambda *_: None, configs=_operations_configs)
    assert report["violation_count"] == 0, report["violations"]


@pytest.mark.parametrize("where,broken,name", SIMULATOR_FAULTS, ids=[f[0][1] for f in SIMULATOR_FAULTS])
def test_the_soak_reports_an_operations_rule_broken_in_the_simulator(monkeypatch, where, broken, name):
    monkeypatch.setattr(*where, broken)
    report = soak(1_500, seed=0, log=lambda *_: None, configs=_operations_configs)
    assert report["violations"].get(name, 0) > 0, report["violations"]
