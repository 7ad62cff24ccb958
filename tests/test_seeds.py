"""Seeds trained together (`run.py seeds=[...]`): each seed starts from the parameters of its single
run, one stacked update equals the seeds' single updates to 1e-6, a stacked run reproduces itself
bit for bit, a seed that goes NaN leaves the others as they were, and every trainer runs stacked."""

from __future__ import annotations

import json

import pytest
import torch
from conftest import DEVICES, FOUR_ITERATIONS, assert_stacked_step_is_each_seeds_own, run_py
from conftest import train_log_without_timing as _log
from omegaconf import OmegaConf
from tensordict.nn import InteractionType, set_interaction_type

from uam_torchrl import train as train_module
from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.algorithms.stacked_td import StackedTD
from uam_torchrl.checkpoint import load_checkpoint
from uam_torchrl.cli import compose_config, composed_run
from uam_torchrl.env import UAMEnv
from uam_torchrl.eval_agents import read_evaluation
from uam_torchrl.models.actors import LOGITS_KEY, MASK_KEY
from uam_torchrl.rundir import is_finished, is_run_dir
from uam_torchrl.seeds import SeedsPolicy, Stream, generators
from uam_torchrl.train import seed_run, train

TINY = [o for o in FOUR_ITERATIONS if not o.startswith("algo=")]


def _run(*overrides: str):
    cfg = compose_config([*TINY, *overrides])
    return composed_run(cfg)


def test_each_block_of_an_env_of_seeds_is_that_seeds_own_env():
    """An env of seeds [5, 0, 7] with 3 sub-environments each, stepped with the same actions as three
    envs of their own: every output of every block equal to its own env's, through an automatic
    reset (env/streams.py)."""
    from uam_torchrl.env import EnvConfig
    from uam_torchrl.env.actions import random_valid_action

    n, seeds = 3, (5, 0, 7)
    config = EnvConfig(episode_length_s=900.0)
    together = UAMEnv(config, num_envs=n * len(seeds), seed=list(seeds))
    alone = [UAMEnv(config, num_envs=n, seed=seed) for seed in seeds]
    generator = torch.Generator().manual_seed(3)
    td, tds = together.reset(), [env.reset() for env in alone]
    for _ in range(int(1.5 * together.num_steps)):
        action = random_valid_action(td["agents", "action_mask"], generator)
        td.set(together.action_key, action)
        for k, (env, own) in enumerate(zip(alone, tds)):
            own.set(env.action_key, action[k * n : (k + 1) * n])
        out, td = together.step_and_maybe_reset(td)
        outs = [env.step_and_maybe_reset(own) for env, own in zip(alone, tds)]
        tds = [next_td for _, next_td in outs]
        for k, (own_out, _) in enumerate(outs):
            for key in own_out.keys(True, True):
                assert torch.equal(out[key][k * n : (k + 1) * n], own_out[key]), key
    assert together.seed_count == 3 and len(together.rng_state()) == 3


@pytest.mark.parametrize("algo", ["commnet_ctde", "hybrid", "iac", "dqn"])
def test_each_seed_starts_from_its_single_runs_parameters(algo, tmp_path):
    """Zero training episodes: the checkpoint holds the initial parameters, the stacked seeds' equal
    to the last bit those of `run.py seed=<k>`."""
    train(_run(f"algo={algo}", "train.episodes=0", "seeds=[3,1]"), tmp_path / "stacked")
    train(_run(f"algo={algo}", "train.episodes=0", "seed=1"), tmp_path / "single")
    stacked = load_checkpoint(tmp_path / "stacked" / "seed_1")["algo"]
    single = load_checkpoint(tmp_path / "single")["algo"]
    other = load_checkpoint(tmp_path / "stacked" / "seed_3")["algo"]
    flat = [(k, v) for part in single.values() for k, v in part.items() if isinstance(v, torch.Tensor)]
    assert flat, "no parameters compared"
    for part, values in single.items():
        for key, value in values.items():
            if isinstance(value, torch.Tensor):
                assert torch.equal(stacked[part][key], value), (part, key)
    assert any(
        isinstance(v, torch.Tensor) and v.is_floating_point() and not torch.equal(other[p][k], v)
        for p, values in single.items()
        for k, v in values.items()
    ), "seed 3 drew seed 1's parameters"


EPISODE_COLUMNS = ("episode_reward", "services", "landings", "passengers_served", "passengers_lost", "aircraft_lost")


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("algo", ["commnet_ctde", "dqn", "commnet_mappo", "monte_carlo"])
def test_each_seeds_first_episodes_are_its_single_runs(algo, device, tmp_path):
    """Before any update, a seed in a stack acts and is simulated exactly as its single run: the
    first iteration's episodes (its own env stream, its own policy on its block, its own torch
    streams: on CUDA the GPU generator's too) equal `run.py seed=<k>`'s, every agent's reward included."""
    overrides = [f"algo={algo}", "train.episodes=2", "train.num_envs=2", f"device={device}"]
    train(_run(*overrides, "seeds=[3,1]"), tmp_path / "stacked")
    train(_run(*overrides, "seed=1"), tmp_path / "single")
    if algo == "monte_carlo":  # nothing trains: the evaluation is the seed's own
        assert read_evaluation(tmp_path / "stacked" / "seed_1") == read_evaluation(tmp_path / "single")
        return
    stacked, single = (
        _log(tmp_path / "stacked" / "seed_1")[0],
        _log(tmp_path / "single")[0],
    )
    columns = [c for c in single if c in EPISODE_COLUMNS or c.startswith("agent")]
    assert len(columns) >= 16
    assert {c: stacked[c] for c in columns} == {c: single[c] for c in columns}
    assert _log(tmp_path / "stacked" / "seed_3")[0]["episode_reward"] != single["episode_reward"]


def _same_states(a: Stream, b: Stream) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.get_state(), b.get_state(), strict=True))


def test_a_stream_holds_each_of_its_generators_as_its_own():
    """A seed's stream over two generators (the CPU's and a stand-in for a GPU's, as
    ``generators("cuda")`` gives): inside it both draw as a run of its own would, from where it
    stopped; outside it they are as they were; a state of the wrong length is refused, naming both."""
    gpu_like = torch.Generator().manual_seed(7)
    pair = (torch.default_generator, gpu_like)
    torch.manual_seed(1)
    stream = Stream.current(pair)
    alone = [torch.rand(3), torch.rand(3, generator=gpu_like), torch.rand(2), torch.rand(2, generator=gpu_like)]
    torch.manual_seed(99)
    gpu_like.manual_seed(98)
    outer = [generator.get_state() for generator in pair]
    with stream:
        drawn = [torch.rand(3), torch.rand(3, generator=gpu_like)]
    assert all(torch.equal(g.get_state(), state) for g, state in zip(pair, outer))
    with stream:
        drawn += [torch.rand(2), torch.rand(2, generator=gpu_like)]
    assert all(torch.equal(a, b) for a, b in zip(drawn, alone))
    assert generators("cpu") == (torch.default_generator,)
    with pytest.raises(ValueError, match=r"1 random states for a stream of 2 generators \(cpu, cpu\)"):
        Stream([torch.get_rng_state()], pair)
    with pytest.raises(TypeError, match="a list of generator states, one per generator; got one tensor"):
        Stream(torch.get_rng_state())


def test_a_checkpoint_holds_the_gpus_generator_beside_the_cpus():
    """What a checkpoint keeps of a member's stream: on a CPU run the CPU generator alone (as
    before); on CUDA also the GPU's ("torch_device", here a stand-in), restored on resume."""
    from uam_torchrl.train import _restore_stream, _stream_checkpoint

    assert set(_stream_checkpoint(Stream.current())) == {"torch"}
    gpu_like = torch.Generator().manual_seed(5)
    stream = Stream.current((torch.default_generator, gpu_like))
    saved = _stream_checkpoint(stream)
    assert set(saved) == {"torch", "torch_device"}
    with stream:
        after_save = [torch.rand(2), torch.rand(2, generator=gpu_like)]
    _restore_stream(stream, saved)
    with stream:
        assert all(torch.equal(a, b) for a, b in zip([torch.rand(2), torch.rand(2, generator=gpu_like)], after_save))
    _restore_stream(stream, {"torch": saved["torch"]})  # a checkpoint without it: the GPU's draws on
    with stream:
        assert torch.equal(torch.rand(2), after_save[0])
        assert not torch.equal(torch.rand(2, generator=gpu_like), after_save[1])


@pytest.mark.parametrize("seeds", ["seed=0", "seeds=[0,1]"])
def test_training_keeps_every_generator_of_the_device_in_each_checkpoint(seeds, tmp_path, monkeypatch):
    """train() builds each member's stream over ``generators(run.device)`` and checkpoints all of
    them: with a stand-in for the GPU's generator, a single run's and each seed's latest.pt hold its
    state as "torch_device" (nothing draws from the stand-in, so it is the state it started in)."""
    from uam_torchrl import train as training
    from uam_torchrl.checkpoint import load_checkpoint

    gpu_like = torch.Generator().manual_seed(11)
    started = gpu_like.get_state()
    monkeypatch.setattr(training, "generators", lambda device: (torch.default_generator, gpu_like))
    train(_run("algo=commnet_ctde", seeds), tmp_path)
    run_dirs = [tmp_path] if seeds == "seed=0" else [tmp_path / "seed_0", tmp_path / "seed_1"]
    for run_dir in run_dirs:
        rng = load_checkpoint(run_dir)["rng"]
        assert set(rng) == {"torch", "torch_device", "env"}
        assert torch.equal(rng["torch_device"], started)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_a_stream_on_cuda_holds_the_gpus_generator():
    torch.manual_seed(3)
    stream = Stream.current(generators("cuda"))
    alone = torch.rand(4, device="cuda")
    torch.manual_seed(4)
    with stream:
        assert torch.equal(torch.rand(4, device="cuda"), alone)


def _blocks_of_seeds(algo: str, seeds: list[int], per_seed: int):
    """An env of one block of ``per_seed`` sub-environments per seed, each seed's algorithm built
    as a run of seeds builds it, and the torch stream state each seed starts from (``algo``: the
    preset, then any overrides, space-separated)."""
    preset, *overrides = algo.split()
    run = _run(f"algo={preset}", *overrides)
    env = UAMEnv(run.env, num_envs=per_seed * len(seeds), seed=seeds)
    algos, states = [], []
    for seed in seeds:
        torch.manual_seed(seed)
        algos.append(build_algorithm(seed_run(run, seed), env))
        states.append(torch.get_rng_state())
    return env, algos, states


@pytest.mark.parametrize(
    "algo", ["commnet_ctde", "hybrid", "dnn", "commnet_mappo", "iac", "commnet_mappo actor.prior=greedy_local"]
)
def test_the_seeds_policy_samples_each_block_as_its_seeds_own_policy_bit_for_bit(algo):
    """The actor-critics' masked categorical actors sample with one distribution over all blocks,
    each seed drawing its rows in its own stream: over several steps every action, log-probability
    and logit equals what each seed's own policy gives on its block in its stream, and the streams
    end where the seeds' own end."""
    per_seed = 3
    env, algos, states = _blocks_of_seeds(algo, [3, 1, 4], per_seed)
    streams, own_streams = [Stream([s]) for s in states], [Stream([s]) for s in states]
    policy = SeedsPolicy([a.policy for a in algos], streams, MASK_KEY, env.action_key)
    assert policy.distribution is not None
    keys = [env.action_key, ("agents", "action_log_prob"), LOGITS_KEY]
    td = env.reset()
    with set_interaction_type(InteractionType.RANDOM):
        for _ in range(4):
            together = policy(td.clone())
            own = []
            for algo, stream, block in zip(algos, own_streams, td.clone().split(per_seed)):
                with stream:
                    own.append(algo.policy(block))
            for key in keys:
                assert torch.equal(together.get(key), torch.cat([o.get(key) for o in own])), key
            td = env.step_mdp(env.step(together))
    assert all(_same_states(a, b) for a, b in zip(streams, own_streams))


def test_the_seeds_policy_runs_dqns_epsilon_greedy_as_each_seeds_own_policy():
    """A policy that is no masked categorical actor (DQN's ε-greedy Q-network) runs whole on each
    block in its seed's stream: the actions are each seed's own policy's, bit for bit."""
    env, algos, states = _blocks_of_seeds("dqn", [0, 1], 2)
    policy = SeedsPolicy([a.policy for a in algos], [Stream([s]) for s in states], MASK_KEY, env.action_key)
    assert policy.distribution is None
    td = env.reset()
    with set_interaction_type(InteractionType.RANDOM):
        together = policy(td.clone()).get(env.action_key)
        own = []
        for algo, state, block in zip(algos, states, td.clone().split(2)):
            with Stream([state]):
                own.append(algo.policy(block).get(env.action_key))
    assert torch.equal(together, torch.cat(own))


def test_a_seed_whose_network_fails_acts_on_as_its_first_valid_action_and_leaves_the_others():
    """On the shared-distribution path, seed 1's network giving NaN logits makes seed 1 a failed
    seed before the shared distribution: its block takes the first valid action with zero logits and log-probabilities,
    and seeds 0 and 2 act bit for bit as their own policies."""
    per_seed = 2
    env, algos, states = _blocks_of_seeds("commnet_ctde", [0, 1, 2], per_seed)
    with torch.no_grad():
        next(algos[1].policy.parameters()).fill_(float("nan"))
    policy = SeedsPolicy([a.policy for a in algos], [Stream([s]) for s in states], MASK_KEY, env.action_key)
    td = env.reset()
    with set_interaction_type(InteractionType.RANDOM):
        together = policy(td.clone())
        own = []
        for algo, state, block in zip(algos, states, td.clone().split(per_seed)):
            with Stream([state]):
                own.append(algo.policy(block) if algo is not algos[1] else None)
    assert list(policy.failed) == [1] and "not finite" in str(policy.failed[1])
    blocks = together.split(per_seed)
    assert torch.equal(blocks[1].get(env.action_key), td.split(per_seed)[1].get(MASK_KEY).int().argmax(-1))
    assert not blocks[1].get(LOGITS_KEY).any() and not blocks[1].get(("agents", "action_log_prob")).any()
    for k in (0, 2):
        for key in (env.action_key, ("agents", "action_log_prob"), LOGITS_KEY):
            assert torch.equal(blocks[k].get(key), own[k].get(key)), (k, key)


@pytest.mark.parametrize("algo", ["dqn", "commnet_mappo", "iac"])
def test_a_seed_updated_on_its_own_is_its_single_run_bit_for_bit(algo, tmp_path):
    """PPO, DQN and IAC update seed by seed, with the single run's code on the seed's own batch and
    stream: the whole run of a seed in a stack (every train_log row, losses included, and the
    evaluation) is `run.py seed=<k>`'s."""
    overrides = [f"algo={algo}", "train.episodes=4", "train.num_envs=2"]
    if algo == "dqn":  # 20 of its 100 gradient steps per iteration prove the same
        overrides.append("trainer.updates_per_batch=20")
    train(_run(*overrides, "seeds=[3,1]"), tmp_path / "stacked")
    train(_run(*overrides, "seed=1"), tmp_path / "single")
    stacked, single = (
        _log(tmp_path / "stacked" / "seed_1"),
        _log(tmp_path / "single"),
    )
    assert len(single) == 2 and stacked == single
    assert read_evaluation(tmp_path / "stacked" / "seed_1") == read_evaluation(tmp_path / "single")


def _seed_algos(algo: str, seeds: list[int], *overrides: str, copies: int = 2, **trainer):
    """The seeds' algorithms and streams as a stacked run builds them, the same built again as
    their single runs build them (``copies - 1`` times), and a 1-env episode each."""
    run = _run(f"algo={algo}", *overrides, *[f"trainer.{k}={v}" for k, v in trainer.items()])
    env = UAMEnv(run.env, num_envs=len(seeds), seed=seeds)
    built = [([], []) for _ in range(copies)]
    for algos, streams in built:
        for seed in seeds:
            torch.manual_seed(seed)
            algos.append(build_algorithm(seed_run(run, seed), env))
            streams.append(Stream.current())
    torch.manual_seed(0)
    batch = env.rollout(env.num_steps, policy=built[0][0][0].policy, break_when_any_done=False)
    return *built, batch.split(1)


@pytest.mark.parametrize(
    "algo, overrides",
    [
        ("commnet_ctde", ()),
        ("hybrid", ()),
        ("dnn", ()),
        ("iac", ()),
        ("commnet_ctde", ("trainer.td_lambda=0.9",)),  # TD(λ) targets carried by the sample, no V(s')
        ("dnn", ("trainer.entropy_coeff=0.01",)),  # the entropy bonus, a mean over each seed's own batch
        ("commnet_ctde", ("actor.comm_range_m=20000",)),  # a ranged CommNet reads the positions too
    ],
)
def test_a_stacked_step_gives_each_seed_the_gradients_of_its_own_step(algo, overrides):
    """On the same mini-batch, the stacked losses and gradients are each seed's own, to 1e-6."""
    (algos, streams), (singles, _), batches = _seed_algos(algo, [0, 1], *overrides, updates_per_episode=1)
    stacked = StackedTD(algos)
    columns = []
    for algo_k, stream, batch in zip(algos, streams, batches):
        with stream:
            columns.append(algo_k.draws(batch))
    entropy_bonus = any(o.startswith("trainer.entropy_coeff") for o in overrides)
    assert_stacked_step_is_each_seeds_own(stacked, singles, columns, entropy_bonus=entropy_bonus)


def test_an_actor_with_a_network_per_agent_updates_its_seeds_one_by_one():
    """actor.share_params=false keeps its parameters outside nn.Linear modules: not stacked."""
    (algos, _), _, _ = _seed_algos("dnn", [0, 1], "actor.share_params=false", updates_per_episode=1)
    assert type(algos[0]).together(algos) is None
    assert type(algos[0]).together(_seed_algos("dnn", [0, 1])[0][0]) is not None


def _one_ulp_away(algos, generator: torch.Generator) -> None:
    """Every float parameter of each algorithm's actor and critic moved by one ulp (the next float32
    up or down, at random): the smallest change float arithmetic can make."""
    for algo in algos:
        state = algo.state_dict()
        for part in ("actor", "critic"):
            for key, value in state[part].items():
                if value.is_floating_point():
                    up = torch.randint(0, 2, value.shape, generator=generator, dtype=torch.bool)
                    inf = torch.tensor(float("inf"), dtype=value.dtype)
                    state[part][key] = torch.where(up, value.nextafter(inf), value.nextafter(-inf))
        algo.load_state_dict(state)


def _updated(algos, streams, batches) -> list[dict]:
    logs = []
    for algo, stream, batch in zip(algos, streams, batches):
        with stream:
            logs.append(algo.update(batch.clone()))
    return logs


def _log_distance(logs: list[dict], others: list[dict]) -> float:
    """The largest difference of two updates' logs, relative where a value exceeds 1 (pytest.approx's
    rel=abs=tolerance test passes at this tolerance)."""
    return max(abs(a[name] - b[name]) / max(1.0, abs(b[name])) for a, b in zip(logs, others) for name in b)


def _parameter_distance(algos, others, part: str) -> float:
    """The largest difference of a ``part`` parameter between each algorithm and its counterpart."""
    distance = 0.0
    for algo, other in zip(algos, others):
        mine = algo.state_dict()[part]
        for key, value in other.state_dict()[part].items():
            distance = max(distance, (mine[key] - value).abs().max().item())
    return distance


@pytest.mark.parametrize("algo", ["commnet_ctde", "hybrid", "dnn", "iac"])
@pytest.mark.parametrize("steps", [1, 10])
def test_a_stacked_update_matches_each_seeds_own_update(algo, steps):
    """The same batch, the same replay draws (the seeds' streams end equal): one stacked gradient
    step gives each seed the losses and gradient norms of its own update to 1e-6, and its parameters
    and Adam moments to within 1/500 of a step (lr). Not 1e-6: in its first steps Adam moves an
    element by about lr · g / (|g| + 1e-8), so where g is ~1e-7 the 1e-9 rounding of a batched
    matrix product changes the step by a percent: up to 3e-6 for the critic's lr of 2.5e-3 (hybrid,
    measured).

    Ten steps: each step's rounding difference changes the next steps' gradients, and Adam turns a
    rounding of a gradient near 0 into a share of lr, so the differences compound, by how much
    depending on the CPU's matrix products (on an AMD EPYC with AVX-512: logs 8e-6 apart, iac's
    critic 0.6 % of lr, beyond 1e-6 and 1/500). No fixed tolerance is float rounding's on every CPU,
    so the test measures that growth on the CPU it runs on: G, how far the seeds' own ten steps
    end from the same ten steps started one ulp away (_one_ulp_away), for the logs and per network.
    The stacked update rounds differently at each of the ten steps, and each such difference grows
    over the steps after it, no more than the ten over which G grew: to first order (an estimate,
    not a bound) the stacked result lies within steps · G of the seed's own; never below one step's
    1e-6 and 1/500 of lr. Measured on that CPU: G from 3e-4 lr (commnet_ctde's actor) to 0.28 lr
    (iac's critic: an element near a gradient's sign change), the stacked difference at most 1.9 G
    (logs: 3.5 G). Ten steps that each reuse the first mini-batch instead of drawing their own end
    12 to 16 lr away (measured): the tolerance must stay under half of ten whole steps, where it
    could no longer tell such a bug from rounding, or the test fails."""
    built = _seed_algos(algo, [0, 1], copies=3, updates_per_episode=steps)
    (algos, streams), (singles, single_streams), (nudged, nudged_streams), batches = built
    expected = _updated(singles, single_streams, batches)
    stacked = StackedTD(algos)
    got = stacked.update([b.clone() for b in batches], streams)
    stacked.write_back()
    config = algos[0].config
    lr = {"actor": config.lr_actor, "critic": config.lr_critic}
    log_tolerance, step = 1e-6, {part: lr[part] / 500 for part in lr}
    if steps > 1:
        _one_ulp_away(nudged, torch.Generator().manual_seed(0))
        nudged_logs = _updated(nudged, nudged_streams, batches)
        log_tolerance = max(log_tolerance, steps * _log_distance(nudged_logs, expected))
        for part in step:
            step[part] = max(step[part], steps * _parameter_distance(nudged, singles, part))
            assert step[part] < steps * lr[part] / 2, f"{part}: float rounding alone moves ten steps too far"
    for seed_logs, single_logs in zip(got, expected):
        assert set(seed_logs) == set(single_logs)
        for name, value in single_logs.items():
            assert seed_logs[name] == pytest.approx(value, rel=log_tolerance, abs=log_tolerance), name
    for algo_k, single in zip(algos, singles):
        assert algo_k.updates == single.updates == steps
        mine, theirs = algo_k.state_dict(), single.state_dict()
        for part in ("actor", "critic"):
            for key, value in theirs[part].items():
                assert torch.allclose(mine[part][key], value, rtol=0, atol=step[part]), (part, key)
            for index, state in theirs[f"{part}_optimizer"]["state"].items():
                for key, value in state.items():
                    scale = value.abs().max().item()
                    assert torch.allclose(mine[f"{part}_optimizer"]["state"][index][key], value, atol=1e-3 * scale), key
    for stream, single_stream in zip(streams, single_streams):  # the same replay draws
        assert _same_states(stream, single_stream)


def test_a_seed_that_goes_nan_leaves_the_others_as_they_were(tmp_path, monkeypatch):
    """Seed 1's parameters poisoned from the start: it stops with its error.txt, and seed 0 trains,
    logs and evaluates exactly as beside a healthy seed 1; the run reports the seed that stopped."""
    train(_run("algo=commnet_ctde", "seeds=[0,1]"), tmp_path / "healthy")
    build = train_module.build_algorithm

    def poisoned(run, env):
        algo = build(run, env)
        if run.seed == 1:
            with torch.no_grad():
                next(algo.policy.parameters()).fill_(float("nan"))
        return algo

    monkeypatch.setattr(train_module, "build_algorithm", poisoned)
    with pytest.raises(RuntimeError, match=r"seeds \[1\] did not finish"):
        train(_run("algo=commnet_ctde", "seeds=[0,1]"), tmp_path / "poisoned")
    poisoned_dir = tmp_path / "poisoned"
    assert "seed 1 stopped at iteration 1" in (poisoned_dir / "seed_1" / "error.txt").read_text()
    assert not is_finished(poisoned_dir / "seed_1") and not is_finished(poisoned_dir)
    assert _log(poisoned_dir / "seed_0") == _log(tmp_path / "healthy" / "seed_0")
    assert read_evaluation(poisoned_dir / "seed_0") == read_evaluation(tmp_path / "healthy" / "seed_0")


@pytest.mark.slow  # run.py twice: a sweep of runs of seeds, and one of them again
def test_runs_of_seeds_sweep_through_run_py_and_reproduce_themselves(tmp_path):
    """`run.py -m algo=commnet_ctde,monte_carlo seeds=[2,0]`: a job per setting, each a run of seeds
    whose seed directories are the runs (the report's discovery), and the same command again gives
    the same bits. Every trainer runs stacked in the in-process tests above."""
    sweep = tmp_path / "sweep"
    done = run_py(
        tmp_path,
        "-m",
        "algo=commnet_ctde,monte_carlo",  # PPO, DQN: test_a_seed_updated_on_its_own_is_its_single_run_bit_for_bit
        *TINY,
        "seeds=[2,0]",
        f"hydra.sweep.dir={sweep}",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir())
    assert [p.name for p in jobs] == [
        "0_commnet_ctde_pomdp_seeds2_0",
        "1_monte_carlo_pomdp_seeds2_0",
    ]
    for job in jobs:
        assert is_finished(job) and not is_run_dir(job), job  # its seeds' directories are the runs
        for seed in (2, 0):
            seed_dir = job / f"seed_{seed}"
            assert is_run_dir(seed_dir)
            metrics = json.loads((seed_dir / "metrics.json").read_text())
            assert metrics["seed"] == seed and OmegaConf.load(seed_dir / "config.yaml").seeds is None
            if "monte_carlo" not in job.name:
                assert [int(r["iteration"]) for r in _log(seed_dir)] == [1, 2, 3, 4]
                assert load_checkpoint(seed_dir)["iteration"] == 4
    again = tmp_path / "again"
    done = run_py(tmp_path, "algo=commnet_ctde", *TINY, "seeds=[2,0]", f"hydra.run.dir={again}")
    assert done.returncode == 0, done.stderr[-3000:]
    for seed in (2, 0):
        first, second = jobs[0] / f"seed_{seed}", again / f"seed_{seed}"
        assert _log(first) == _log(second)
        assert read_evaluation(first) == read_evaluation(second)
        a, b = load_checkpoint(first)["algo"]["actor"], load_checkpoint(second)["algo"]["actor"]
        assert all(torch.equal(a[k], b[k]) for k in a)
