"""env.compile: the compiled step gives the same bits as the eager one, and a compiler that is
missing or fails is named in a warning while the env goes on eager."""

from __future__ import annotations

import warnings

import pytest
import torch

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env import compile as step_compile
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.config import SPEC_V1_RULES

NEEDS_COMPILER = pytest.mark.skipif(
    step_compile.unavailable_reason(torch.device("cpu")) is not None,
    reason=f"{step_compile.unavailable_reason(torch.device('cpu'))}",
)


def rollout(config: EnvConfig, *, num_envs: int = 6, steps: int = 250, seed: int = 3) -> list:
    """Every output of a seeded random rollout through two automatic resets (T = 120)."""
    env = UAMEnv(config, num_envs=num_envs, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    outputs = [td.clone()]
    for _ in range(steps):
        td.set(env.action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
        out, td = env.step_and_maybe_reset(td)
        outputs.append(out.clone())
    return env, outputs


def assert_same_bits(eager: list, compiled: list) -> None:
    assert len(eager) == len(compiled)
    for t, (a, b) in enumerate(zip(eager, compiled)):
        keys = set(a.keys(True, True))
        assert keys == set(b.keys(True, True)), t
        for key in keys:
            assert a.get(key).dtype == b.get(key).dtype, (t, key)
            assert torch.equal(a.get(key), b.get(key)), f"step {t}: {key} differs"


@NEEDS_COMPILER
@pytest.mark.parametrize(
    "rules",
    [
        {},  # the calibrated default, POMDP
        # SPEC's first rules (aircraft lost at 0 kWh, hover, the paper's reward shaping), FOMDP, k nearest
        # with the seen queues, first visits paid for at most 2 pads, and every operation of
        # env=operations (reserve, capacity, charging curve, demand by time of day)
        {
            **SPEC_V1_RULES,
            "obs_mode": "fomdp",
            "observation": {"nearest_aircraft": 4, "nearest_vertiports": 3, "vertiport_queues": True},
            "reward": {**SPEC_V1_RULES["reward"], "vertiport_visit_limit": 2},
            "reserve": {"soc": 0.2},
            "capacity": {"fatos": 1, "stands": 4, "chargers": 2},
            "battery": {"taper_soc": 0.8},
            "demand": {"profile": "nhts_weekday", "start_hour": 6.0, "start_hour_max": 20.0},
        },
        # each environment its own generated city (env=cities), the egocentric observation, a reserve
        {
            "observation": {"frame": "egocentric", "nearest_aircraft": 3, "nearest_vertiports": 6},
            "cities": {"enabled": True, "train_seeds": [0, 40], "vertiports": [3, 8]},
            "reserve": {"soc": 0.2},
        },
    ],
    ids=["default", "spec_v1_fomdp_nearest_operations", "cities_egocentric_reserve"],
)
@pytest.mark.slow
def test_compiled_step_gives_the_eager_bits(rules):
    eager_env, eager = rollout(EnvConfig(**rules, compile=False))
    compiled_env, compiled = rollout(EnvConfig(**rules, compile=True))
    assert not eager_env.compiled and compiled_env.compiled  # it did not fall back
    assert_same_bits(eager, compiled)
    # The rollout crossed resets and moved aircraft: the comparison is not of idle envs.
    assert any(bool(out["next", "done"].any()) for out in compiled[1:])
    assert any(float(out["next", "agents", "info", "landings"].sum()) > 0 for out in compiled[1:])


def test_auto_compiles_only_large_cpu_batches(monkeypatch):
    monkeypatch.setattr(step_compile, "unavailable_reason", lambda device: None)
    cpu = torch.device("cpu")
    assert step_compile.resolve(None, cpu, step_compile.AUTO_MIN_ENVS)
    assert not step_compile.resolve(None, cpu, step_compile.AUTO_MIN_ENVS - 1)
    assert not step_compile.resolve(None, torch.device("cuda"), 4096)  # not measured on a GPU: eager
    assert step_compile.resolve(True, cpu, 1) and not step_compile.resolve(False, cpu, 4096)
    assert not UAMEnv(EnvConfig(), num_envs=4).compiled


def test_a_missing_compiler_is_named_and_the_env_runs_eager(monkeypatch):
    monkeypatch.setattr(
        step_compile,
        "unavailable_reason",
        lambda device: "no C++ compiler ('g++', 'c++') is on PATH for Inductor's CPU code",
    )
    with pytest.warns(UserWarning, match=r"env.compile=true: no C\+\+ compiler \('g\+\+', 'c\+\+'\) is on PATH.*eager"):
        env = UAMEnv(EnvConfig(compile=True), num_envs=2, seed=0)
    assert not env.compiled
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # auto says nothing: eager is what it would pick anyway
        assert not step_compile.resolve(None, torch.device("cpu"), 4096)
    env.rollout(3)


def test_no_cxx_compiler_on_path_is_detected(monkeypatch):
    monkeypatch.setattr(step_compile.shutil, "which", lambda name: None)
    assert "no C++ compiler" in step_compile.unavailable_reason(torch.device("cpu"))
    assert "only on CPU and CUDA" in step_compile.unavailable_reason(torch.device("meta"))


def test_a_failing_compile_warns_and_the_step_goes_on_eager(monkeypatch):
    import torch._dynamo.exc

    def failing(method):
        def run(*args):
            raise torch._dynamo.exc.TorchDynamoException("backend 'inductor' raised: cannot find cl.exe")

        return run

    monkeypatch.setattr(step_compile, "compiled", failing)
    monkeypatch.setattr(step_compile, "unavailable_reason", lambda device: None)
    config = EnvConfig(compile=True)
    with pytest.warns(
        UserWarning,
        match=r"env.compile: torch.compile failed \(backend 'inductor' raised: cannot "
        r"find cl.exe\); the simulator runs its eager step",
    ):
        env, outputs = rollout(config, steps=130)
    assert not env.compiled
    _, eager = rollout(EnvConfig(compile=False), steps=130)
    assert_same_bits(eager, outputs)


@pytest.mark.parametrize("value", ["yes", 1, 0.5])
def test_compile_must_be_a_bool_or_none(value):
    with pytest.raises(
        ValueError,
        match=rf"EnvConfig.compile = {value!r} is not allowed; expected true, false or "
        r"null \(auto\)",
    ):
        EnvConfig(compile=value)
