"""The training loop: collect whole episodes with TorchRL's Collector, update, log, checkpoint.

Each iteration collects one episode in each of ``train.num_envs`` environments (frames_per_batch =
num_envs × T), so iterations end on episode boundaries and a resumed run starts fresh episodes.

A run of ``seeds=[...]`` trains its seeds together (uam_torchrl/seeds.py): one env of num_envs
sub-environments per seed, one collector, and per seed a :class:`Member`, which holds what a single
run holds (algorithm, random stream, logger, directory ``seed_<k>/``). A single run is one member.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from tqdm import tqdm

from uam_torchrl.algorithms import Algorithm, build_algorithm
from uam_torchrl.checkpoint import (
    best_window_iteration,
    complete_iteration_file,
    drop_resume_only,
    load_checkpoint,
    save_checkpoint,
    window_ends,
)
from uam_torchrl.config import RunConfig
from uam_torchrl.env import UAMEnv
from uam_torchrl.evaluate import evaluate_to, run_episodes
from uam_torchrl.loggers import CSVLog, RunLogger
from uam_torchrl.metrics import episode_values, training_row
from uam_torchrl.models.actors import MASK_KEY
from uam_torchrl.rundir import (
    CHECKPOINTS,
    CONFIG,
    ERROR,
    TRAIN_LOG,
    is_finished,
    iteration_file,
    remove_interrupted_writes,
    seed_dir,
    write_text_atomic,
)
from uam_torchrl.seeds import (
    SeedsPolicy,
    Stream,
    commit_checkpoints,
    generators,
    recover,
    stage_checkpoint,
)


@dataclasses.dataclass
class Member:
    """One seed of a training: its own config (``seed`` its seed), algorithm, directory, torch
    random stream and logger, and how far it got."""

    run: RunConfig
    algo: Algorithm
    run_dir: Path
    stream: Stream
    block: int = 0  # its block of the env's sub-environments and random streams
    start_iteration: int = 0
    episodes_done: int = 0
    logger: RunLogger | None = None
    failure: str | None = None  # why it stopped (its error.txt); the other seeds go on
    metrics: dict | None = None  # its evaluation, once done
    restored: bool = False  # resumed from a checkpoint (of start_iteration), not from the start


def seed_run(run: RunConfig, seed: int) -> RunConfig:
    """The config of seed ``seed`` of a run of seeds: what ``run.py seed=<seed>`` would run."""
    return dataclasses.replace(run, seed=seed, seeds=None)


def _checkpoint_state(member: Member, env: UAMEnv, iteration: int) -> dict:
    env_rng = env.rng_state_before_last_reset
    return {
        "config": OmegaConf.to_container(OmegaConf.structured(member.run)),
        "algo": member.algo.state_dict(),
        "iteration": iteration,
        "episodes": member.episodes_done,
        "env_frames": member.episodes_done * env.num_steps,
        "updates": member.algo.updates,
        # The env generator as it was before the reset that ended the last batch: the next collector
        # resets again, and must draw the same fresh episodes as the uninterrupted run did.
        "rng": {
            **_stream_checkpoint(member.stream),
            "env": env_rng if env.seed_count == 1 else env_rng[member.block],
        },
    }


def _stream_checkpoint(stream: Stream) -> dict:
    """A member's torch random streams as its checkpoint holds them: "torch", the CPU generator's
    state (the only one of a CPU run), and on CUDA "torch_device", the GPU generator's."""
    cpu, *device = stream.get_state()
    return {"torch": cpu, **({"torch_device": device[0]} if device else {})}


def _restore_stream(stream: Stream, rng: dict) -> None:
    """``stream`` as :func:`_stream_checkpoint` saved it in ``rng``; a CUDA run's checkpoint from
    before its GPU generator was saved leaves that generator as it is."""
    states = stream.get_state()
    states[0] = rng["torch"]
    if len(states) > 1 and "torch_device" in rng:
        states[1] = rng["torch_device"]
    stream.set_state(states)


def train(run: RunConfig, run_dir: str | Path, *, resume: bool = False, checkpoint: dict | None = None) -> dict:
    """Train, checkpoint and evaluate into ``run_dir``; returns the evaluation metrics (a run of
    seeds: ``{"seeds": {seed: metrics}}`` plus the seeds' mean services). With ``resume``, continue
    from ``checkpoint`` (a single run whose caller loaded it already), else from the newest
    checkpoint that loads, else from the start."""
    run.validate_training()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    # Adam's second moments of rarely-active inputs decay into subnormal floats, which x86 CPUs
    # compute up to 100x slower: flushed, Algorithm 1's 55 000 steps take ~30 % less time
    # (~90 % less for Adam over IAC's ten critics). Values below 1e-38 become 0; nothing else changes.
    torch.set_flush_denormal(True)
    if run.seeds is None:
        return _train_single(run, run_dir, resume=resume, checkpoint=checkpoint)
    return _train_seeds(run, run_dir, resume=resume)


def _train_single(run: RunConfig, run_dir: Path, *, resume: bool, checkpoint: dict | None) -> dict:
    torch.manual_seed(run.seed)
    env = UAMEnv(run.env, num_envs=run.train.num_envs, device=run.device, seed=run.seed)
    member = Member(run, build_algorithm(run, env), run_dir, Stream(generators=generators(run.device)))
    state = None
    if resume:
        remove_interrupted_writes(run_dir / CHECKPOINTS)
        try:
            state = checkpoint if checkpoint is not None else load_checkpoint(run_dir)
        except FileNotFoundError:  # killed before its first checkpoint: from the start
            state = None
    if state is not None:
        _restore(member, state)
        env.set_rng_state(state["rng"]["env"])
    _refuse_finished_resume(member, resume)
    _train_members([member], env, resumed=resume)
    return member.metrics


def _train_seeds(run: RunConfig, run_dir: Path, *, resume: bool) -> dict:
    """Every seed of ``run.seeds`` not finished yet, trained together from where its committed
    checkpoint left it (grouped by that iteration: seeds are stacked only with seeds at the same one)."""
    dirs = {seed: seed_dir(run_dir, seed) for seed in run.seeds}
    if resume:
        for directory in dirs.values():
            remove_interrupted_writes(directory / CHECKPOINTS)
        recover(run_dir, list(dirs.values()))
    groups: dict[int, list[tuple[int, dict | None]]] = {}
    for seed, directory in dirs.items():
        if is_finished(directory):
            continue
        state = None
        if resume:
            try:
                state = load_checkpoint(directory)
            except FileNotFoundError:
                state = None
        groups.setdefault(0 if state is None else state["iteration"], []).append((seed, state))
    n = run.train.num_envs
    for _, group in sorted(groups.items()):
        seeds = [seed for seed, _ in group]
        env = UAMEnv(run.env, num_envs=n * len(seeds), device=run.device, seed=seeds)
        members = []
        for seed, state in group:
            member_run = seed_run(run, seed)
            torch.manual_seed(seed)  # the seed's initial parameters, as `run.py seed=<seed>` draws them
            algo = build_algorithm(member_run, env)
            stream = Stream.current(generators(run.device))
            member = Member(member_run, algo, dirs[seed], stream, block=len(members))
            dirs[seed].mkdir(parents=True, exist_ok=True)
            write_text_atomic(dirs[seed] / CONFIG, OmegaConf.to_yaml(OmegaConf.structured(member_run)))
            if state is not None:
                _restore(member, state)
            members.append(member)
        if all(state is not None for _, state in group):
            env.set_rng_state([state["rng"]["env"] for _, state in group])
        _train_members(members, env, resumed=resume, together_dir=run_dir)
    failed = {seed: d for seed, d in dirs.items() if not is_finished(d)}
    if failed:
        first = next(iter(failed.values()))
        raise RuntimeError(
            f"seeds {sorted(failed)} did not finish (the others did); the first's traceback: {first / ERROR}"
        )
    from uam_torchrl.eval_agents import read_evaluation

    per_seed = {seed: read_evaluation(d) for seed, d in dirs.items()}
    services = [m["services_per_episode"] for m in per_seed.values()]
    return {
        "seeds": per_seed,
        "services_per_episode": sum(services) / len(services),
        "episodes": per_seed[run.seeds[0]]["episodes"],
    }


def _restore(member: Member, state: dict) -> None:
    # A kill between latest.pt's rename and its iteration file's write left only latest.pt: the
    # iteration file is written from it now (it is latest.pt without the replay), as keep_best needs.
    complete_iteration_file(member.run_dir / CHECKPOINTS, state)
    member.restored = True
    member.algo.load_state_dict(state["algo"])
    member.algo.load_replay_state_dict(state.get("replay"))
    member.start_iteration, member.episodes_done = state["iteration"], state["episodes"]
    member.algo.updates = state.get("updates", 0)
    _restore_stream(member.stream, state["rng"])


def _iterations(member: Member) -> int:
    run = member.run
    return math.ceil(run.train.episodes / run.train.num_envs) if member.algo.trainable else 0


def _refuse_finished_resume(member: Member, resume: bool) -> None:
    if resume and member.start_iteration >= _iterations(member) and is_finished(member.run_dir):
        raise ValueError(
            f"{member.run_dir} is a finished run ({member.start_iteration} of {_iterations(member)} iterations, "
            "metrics.json written): nothing to resume"
        )


def _train_members(members: list[Member], env: UAMEnv, *, resumed: bool, together_dir: Path | None = None) -> None:
    """Train ``members`` (all at the same iteration) on ``env``, then choose and evaluate each one's
    checkpoint into its directory (``member.metrics``)."""
    first = members[0]
    iterations = _iterations(first)
    start_iteration = first.start_iteration
    remaining = max(0, iterations - start_iteration)
    for member in members:
        # Resumed: what was logged after the checkpoint is logged again by the resumed iterations.
        member.logger = RunLogger(
            member.run_dir,
            member.run.logger,
            experiment_name=member.run_dir.name,
            hparams=OmegaConf.to_container(OmegaConf.structured(member.run)),
            resumed_at=start_iteration if resumed else None,
        )
    try:
        # Imitation before the first iteration (a resumed run has it behind it); with train.episodes=0
        # it is all the training, and the run's evaluation is the imitated policy's.
        if first.run.train.imitate is not None:
            from uam_torchrl.imitation import Kickstart, imitate

            for member in members:
                if start_iteration == 0:
                    try:
                        with member.stream:
                            imitate(member.algo, member.run, member.run_dir, member.run.device)
                    except Exception:
                        if together_dir is None:
                            raise
                        # One seed's failure is that seed's: it stops here, the others imitate and train on.
                        _fail(member, 0, "its imitation raised:\n" + traceback.format_exc())
                kickstart = Kickstart.of(member.run, env)
                if kickstart is not None:
                    member.algo.set_kickstart(kickstart)
            if all(member.failure is not None for member in members):
                raise RuntimeError(f"every seed stopped; the first: {first.failure}")
        if remaining:
            _iterate(members, env, iterations, together_dir)
        last = iterations if remaining else start_iteration
        for member in members:
            if member.failure is None:
                with member.stream:
                    # A run with nothing left to train saves its checkpoint, unless it was resumed from
                    # that very checkpoint: saved again, it would hold this env's generators, not the run's.
                    nothing_left = not member.algo.trainable or not remaining
                    _finish(member, env, last, checkpoint=nothing_left and not member.restored)
    finally:
        for member in members:
            member.logger.close()


def _finish(member: Member, env: UAMEnv, last: int, *, checkpoint: bool) -> None:
    run, algo = member.run, member.algo
    if checkpoint:
        save_checkpoint(member.run_dir / CHECKPOINTS, _checkpoint_state(member, env, last), last)
    extra = keep_best(run, algo, member.run_dir, last) if run.train.keep_best and algo.trainable else None
    member.metrics = evaluate_to(member.run_dir, algo.policy, run, extra=extra)
    member.logger.log_evaluation(last, member.metrics)
    drop_resume_only(member.run_dir / CHECKPOINTS, last)


def _fail(member: Member, iteration: int, why: str) -> None:
    member.failure = f"seed {member.run.seed} stopped at iteration {iteration}: {why}"
    (member.run_dir / ERROR).write_text(member.failure + "\n")
    print(member.failure)


def _iterate(members: list[Member], env: UAMEnv, iterations: int, together_dir: Path | None) -> None:
    """Collect and update from the members' iteration + 1 to ``iterations``, logging and
    checkpointing each member."""
    first = members[0]
    run, start_iteration = first.run, first.start_iteration
    remaining = iterations - start_iteration
    n = run.train.num_envs
    frames_per_batch = n * len(members) * env.num_steps
    together = together_dir is not None
    if together:
        # Each seed's own policy on its block: a vmap over the seeds' actors was no faster (the
        # forward at 64 environments is arithmetic; bench/seeds_throughput.py, docs/performance.md).
        policy = SeedsPolicy([m.algo.policy for m in members], [m.stream for m in members], MASK_KEY, env.action_key)
        # A seed stopped before the first iteration (its imitation raised) acts on as a failed policy.
        policy.failed.update({k: RuntimeError(m.failure) for k, m in enumerate(members) if m.failure is not None})
        stacked = type(first.algo).together([m.algo for m in members])
    else:
        policy, stacked = first.algo.policy, None
    streams_at_start = [m.stream.get_state() for m in members]
    collector = Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=remaining * frames_per_batch,
        device=run.device,
        auto_register_policy_transforms=False,
        # On a CPU, each iteration's batch in the collector's one buffer, not a fresh copy: the batch
        # is read (stored in the replay, or learned from on-policy) before the next collection
        # overwrites it, and a fresh copy of hundreds of MB per iteration is memory the kernel maps
        # and zeroes anew, a seventh of the collection's time at 10 seeds (docs/performance.md). On
        # CUDA the caching allocator reuses its memory, and TorchRL would run the whole loop
        # (updates, checkpoints) on a side stream of its own for the shared buffer.
        return_same_td=torch.device(run.device).type == "cpu",
    )
    if start_iteration:  # again: building the collector runs the policy once (DQN draws ε-greedy there)
        for member, state in zip(members, streams_at_start):
            member.stream.set_state(state)
    label = f"{run.algo.name} ({run.env.obs_mode})" + (f", {len(members)} seeds" if together else "")
    progress = tqdm(total=iterations, initial=start_iteration, desc=label, unit="iter", dynamic_ncols=True)
    started = time.perf_counter()
    for iteration, batch in enumerate(collector, start=start_iteration + 1):
        if not batch["next", "done"][:, -1].all():
            raise RuntimeError("a collected batch does not end on episode boundaries")
        collected = time.perf_counter()
        batches = batch.split(n)
        if together:
            for k, error in policy.failed.items():
                if members[k].failure is None:
                    _fail(members[k], iteration, f"its policy raised {error!r}")
        # Before the update, which may rewrite a batch's rewards as the team's (as_team_reward).
        episodes = [training_row(episode_values(part, run.env.battery.capacity_kwh, run.env.dt_s)) for part in batches]
        logs = _update(members, batches, stacked, iteration, isolate=together)
        collector.update_policy_weights_()
        now = time.perf_counter()
        for member, episode_means, log in zip(members, episodes, logs):
            if member.failure is not None:
                continue
            member.episodes_done += n
            row = {"iteration": iteration, **episode_means, **log}
            row.update(
                episodes=member.episodes_done,
                env_frames=member.episodes_done * env.num_steps,
                updates=member.algo.updates,
                # A run of seeds: the whole stack's rate and times, the seeds trained together beside them.
                agent_frames_per_s=batch.numel() * env.num_agents / (now - started),
                collect_s=collected - started,
                update_s=now - collected,
            )
            if together:
                row["seeds_together"] = len(members)
            member.logger.log(iteration, row)
        live = [m for m in members if m.failure is None]
        if not live:
            raise RuntimeError(f"every seed stopped; the first: {members[0].failure}")
        progress.update(1)
        progress.set_postfix(
            reward=f"{row['episode_reward']:.1f}",
            services=f"{row['services']:.1f}",
            fps=f"{row['agent_frames_per_s']:.0f}",
        )
        if iteration % run.train.checkpoint_every == 0 or iteration == iterations:
            _checkpoint(live, env, iteration, stacked, together_dir)
        started = time.perf_counter()
    progress.close()
    collector.shutdown()


def _update(members: list[Member], batches, stacked, iteration: int, *, isolate: bool) -> list[dict]:
    """Each member's update logs: all at once (``stacked``), else member by member in its stream.
    With ``isolate`` (a run of seeds), a member whose update raises or whose parameters become
    non-finite stops and the others go on; a single run's failure is the run's."""
    weights = [m.algo.kickstart.at(iteration) if m.algo.kickstart is not None else None for m in members]
    if stacked is not None:
        logs = stacked.update(batches, [m.stream for m in members])
    else:
        logs = []
        for member, batch in zip(members, batches):
            if member.failure is not None:
                logs.append({})
                continue
            try:
                with member.stream:
                    logs.append(member.algo.update(batch))
            except Exception:
                if not isolate:
                    raise
                _fail(member, iteration, "its update raised:\n" + traceback.format_exc())
                logs.append({})
    for log, weight in zip(logs, weights):
        if weight is not None and log:
            log["kickstart_weight"] = weight
    if isolate:
        for member in members:
            if member.failure is None and not _finite(member.algo):
                _fail(member, iteration, "a parameter became NaN or infinite in its update")
    return logs


def _finite(algo: Algorithm) -> bool:
    tensors = [t for part in algo.state_dict().values() if isinstance(part, dict) for t in part.values()]
    tensors = [t for t in tensors if isinstance(t, torch.Tensor) and t.is_floating_point()]
    return not tensors or bool(torch.stack([t.isfinite().all() for t in tensors]).all())


def _checkpoint(members: list[Member], env: UAMEnv, iteration: int, stacked, together_dir: Path | None) -> None:
    """Each member's checkpoint of ``iteration``; a run of seeds commits them together (seeds.py)."""
    if together_dir is None:
        member = members[0]
        save_checkpoint(
            member.run_dir / CHECKPOINTS,
            _checkpoint_state(member, env, iteration),
            iteration,
            latest_only={"replay": member.algo.replay_state_dict()},
        )
        return
    if stacked is not None:
        stacked.write_back()
    states = []
    for member in members:
        state = _checkpoint_state(member, env, iteration)
        stage_checkpoint(member.run_dir / CHECKPOINTS, state, {"replay": member.algo.replay_state_dict()})
        states.append(state)
    commit_checkpoints(together_dir, [m.run_dir for m in members], states, iteration)


def keep_best(run: RunConfig, algo: Algorithm, run_dir: Path, last: int) -> dict:
    """Load into ``algo`` the checkpoint ``train.keep_best`` chooses (by ``train.keep_best_by``) among
    the run's checkpoints at keep_best, 2·keep_best, … of train_log.csv's iterations (which a resumed
    run continues), ``last`` when there is none; returns the fields that say which for metrics.json."""
    services = [float(row["services"]) for row in CSVLog(run_dir / TRAIN_LOG).read()]  # [] if nothing ran
    window, directory = run.train.keep_best, run_dir / CHECKPOINTS
    chosen = {"keep_best": window, "keep_best_by": run.train.keep_best_by}
    loaded = last  # the iteration whose weights algo holds
    if run.train.keep_best_by == "validation":
        scores = {}
        for loaded in window_ends(len(services), window, directory):
            algo.load_state_dict(load_checkpoint(iteration_file(directory, loaded))["algo"])
            scores[loaded] = validation_services(algo.policy, run)
        best = max(scores, key=scores.get) if scores else None  # the first on a tie
        chosen.update(
            validation_seed=run.train.validation_seed,
            validation_services={str(k): value for k, value in scores.items()},
        )
    else:
        best = best_window_iteration(services, window, directory)
    if best is None:  # fewer iterations than one window: the last iterate
        best = last
    if best != loaded:
        algo.load_state_dict(load_checkpoint(iteration_file(directory, best))["algo"])
    return {"evaluated_iteration": best, **chosen}


def validation_services(policy, run: RunConfig) -> float:
    """Services per episode of ``policy`` on the validation episodes: ``run.eval``'s episodes and
    exploration on ``train.validation_seed`` (``train.validation_episodes`` of them when given)."""
    episodes = run.train.validation_episodes or run.eval.episodes
    validation = dataclasses.replace(
        run.eval, seed=run.train.validation_seed, episodes=episodes, num_envs=min(run.eval.num_envs, episodes)
    )
    return run_episodes(policy, run.env, validation, run.device)["services"].sum(-1).mean().item()
