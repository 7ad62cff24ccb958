"""What seeds trained together in one process share, and what keeps each its own.

``run.py seeds=[0,...,9]`` trains the seeds of one setting in one process (uam_torchrl.train): one
batched env whose blocks of sub-environments are the seeds' (each its own random stream,
env/streams.py), one collector whose policy (:class:`SeedsPolicy`) runs each seed's own policy on
its block, and per seed its own algorithm (parameters, optimizer, replay, exploration), its own
torch random stream (:class:`Stream`) and its own run directory. Algorithms that gain from it
update all seeds at once (``Algorithm.together``); the others update seed by seed.

The seeds' checkpoints of an iteration are committed together (:func:`commit_checkpoints`), so a
run killed at any moment resumes every seed from the same iteration, as the uninterrupted run had
them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase, interaction_type
from torchrl.modules import MaskedCategorical, ProbabilisticActor

from uam_torchrl.checkpoint import _atomic_save, load_checkpoint
from uam_torchrl.rundir import CHECKPOINTS, LATEST_CHECKPOINT, iteration_file, write_json_atomic

COMMIT = "seeds_commit.json"  # in the run's checkpoints/: the iteration every seed's latest.pt is at
STAGED = LATEST_CHECKPOINT + ".staged"  # in a seed's checkpoints/: its next latest.pt, before the commit


def generators(device: str | torch.device) -> tuple[torch.Generator, ...]:
    """torch's default generators that a run's code on ``device`` draws from: the CPU's (the replay's
    and the mini-batches' draws on a CPU run, initial parameters), and on CUDA also the GPU's own,
    from which action sampling and draws of tensors on the GPU come. On MPS torch gives no generator
    object for the GPU's stream: only the CPU's is held there (docs/training.md)."""
    device = torch.device(device)
    if device.type != "cuda":
        return (torch.default_generator,)
    torch.cuda.init()  # the GPUs' default generators exist once CUDA is initialised
    index = device.index if device.index is not None else torch.cuda.current_device()
    return (torch.default_generator, torch.cuda.default_generators[index])


class Stream:
    """A seed's own torch random streams (action sampling, replay draws, mini-batch order): torch's
    default ``generators`` (:func:`generators`: the CPU's, and the GPU's on CUDA) hold them while
    the seed's code runs (``with stream:``), so that code draws exactly as it would in a run of its
    own. ``Stream()`` is the generators themselves (a single run). A state is a list of the
    generators' states, in their order."""

    def __init__(
        self,
        states: Sequence[torch.Tensor] | None = None,
        generators: Sequence[torch.Generator] = (torch.default_generator,),
    ):
        self._generators = tuple(generators)
        self._states = None if states is None else self._checked(states)
        self._outer = None

    @classmethod
    def current(cls, generators: Sequence[torch.Generator] = (torch.default_generator,)) -> Stream:
        """A stream of its own that starts where ``generators`` are now."""
        return cls([generator.get_state() for generator in generators], generators)

    def _checked(self, states: Sequence[torch.Tensor]) -> list[torch.Tensor]:
        if isinstance(states, torch.Tensor):
            raise TypeError("a Stream's state is a list of generator states, one per generator; got one tensor")
        if len(states) != len(self._generators):
            raise ValueError(
                f"{len(states)} random states for a stream of {len(self._generators)} generators "
                f"({', '.join(str(g.device) for g in self._generators)})"
            )
        return [state.clone() for state in states]

    def __enter__(self) -> Stream:
        if self._states is not None:
            self._outer = [generator.get_state() for generator in self._generators]
            for generator, state in zip(self._generators, self._states):
                generator.set_state(state)
        return self

    def __exit__(self, *exc) -> None:
        if self._states is not None:
            self._states = [generator.get_state() for generator in self._generators]
            for generator, state in zip(self._generators, self._outer):
                generator.set_state(state)

    def get_state(self) -> list[torch.Tensor]:
        if self._states is None:
            return [generator.get_state() for generator in self._generators]
        return [state.clone() for state in self._states]

    def set_state(self, states: Sequence[torch.Tensor]) -> None:
        states = self._checked(states)
        if self._states is None:
            for generator, state in zip(self._generators, states):
                generator.set_state(state)
        else:
            self._states = states


def _masked_categorical_parts(policy) -> tuple[TensorDictModuleBase, TensorDictModuleBase] | None:
    """(logits module, distribution module) of a ProbabilisticActor that samples a plain
    MaskedCategorical (no other keyword, no generator of its own) from one logits network and
    writes its log-probability, else None."""
    if not isinstance(policy, ProbabilisticActor) or len(policy.module) != 2:
        return None
    logits, distribution = policy.module
    if distribution.distribution_class is not MaskedCategorical or not distribution.return_log_prob:
        return None
    if distribution.num_samples is not None or len(distribution.out_keys) != 2 or distribution.distribution_kwargs:
        return None
    if getattr(distribution, "_generator", None) is not None or getattr(distribution, "_generator_key", None):
        return None
    if len(logits.out_keys) != 1 or distribution.in_keys[distribution.dist_keys.index("logits")] != logits.out_keys[0]:
        return None
    return logits, distribution


class SeedsPolicy(TensorDictModuleBase):
    """The collector's policy over the shared env: seed k's policy acts on its block of
    sub-environments, drawing from its own stream. A seed whose policy fails (``failed``) acts on
    as its first valid action, drawing nothing, so the other seeds' streams are untouched.

    Masked categorical actors (every actor-critic's) sample with one distribution over all blocks:
    each seed's network computes its block's logits in the seed's stream, and only the draw runs
    seed by seed, as ``Categorical.sample`` draws it; the rows' probabilities and log-probabilities
    are row by row what each seed's own distribution computes, so every seed acts exactly as its own
    policy would (tests/test_seeds.py), without a distribution and tensordict modules per seed
    (docs/performance.md, "Seeds trained together")."""

    def __init__(self, policies: Sequence[TensorDictModuleBase], streams: Sequence[Stream], mask_key, action_key):
        super().__init__()
        self.policies = torch.nn.ModuleList(policies)
        self.streams = list(streams)
        self.in_keys = sorted({key for p in policies for key in p.in_keys}, key=str)
        self.out_keys = sorted({key for p in policies for key in p.out_keys}, key=str)
        self.mask_key, self.action_key = mask_key, action_key
        self.failed: dict[int, BaseException] = {}
        parts = [_masked_categorical_parts(policy) for policy in policies]
        same = all(
            part is not None and part[1].out_keys == parts[0][1].out_keys and part[0].out_keys == parts[0][0].out_keys
            for part in parts
        )
        # The shared path: each seed's logits module, and one distribution module for all blocks.
        self.logits_modules = [part[0] for part in parts] if same else None
        self.distribution = parts[0][1] if same else None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.distribution is not None and interaction_type() is InteractionType.RANDOM:
            return self._sample_masked_categorical(tensordict)
        blocks = self._blocks(tensordict)

        def act(policy, stream, block):
            with stream:
                return policy(block)

        outputs = [self._isolated(k, act, *args) for k, args in enumerate(zip(self.policies, self.streams, blocks))]
        healthy = self._first_healthy(outputs)
        # Every key a policy writes, also those the input carries from the last step already.
        keys = [key for key in healthy.keys(True, True) if key in self.out_keys]
        for k, out in enumerate(outputs):
            if out is None:  # zeros, and the first valid action (the env still steps this block)
                out = healthy.select(*keys).apply(torch.zeros_like)
                out.set(self.action_key, self._first_valid(blocks[k]))
                outputs[k] = out
        for key in keys:
            tensordict.set(key, torch.cat([out.get(key) for out in outputs]))
        return tensordict

    def _blocks(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, ...]:
        return tensordict.split(tensordict.shape[0] // len(self.policies))

    def _first_valid(self, block: TensorDictBase) -> torch.Tensor:
        return block.get(self.mask_key).int().argmax(-1)

    def _isolated(self, k: int, work, *args):
        """``work(*args)`` for seed ``k``, or None once that seed has failed (now or before): one
        seed's failure is that seed's."""
        if k in self.failed:
            return None
        try:
            return work(*args)
        except Exception as error:  # noqa: BLE001
            self.failed[k] = error
            return None

    def _first_healthy(self, outputs: list):
        healthy = next((out for out in outputs if out is not None), None)
        if healthy is None:
            raise RuntimeError(f"every seed's policy failed; the first: {self.failed[min(self.failed)]!r}")
        return healthy

    def _sample_masked_categorical(self, tensordict: TensorDictBase) -> TensorDictBase:
        blocks = self._blocks(tensordict)
        size = blocks[0].shape[0]
        logits_key = self.logits_modules[0].out_keys[0]
        distribution = self.distribution

        def seed_logits(logits_module, stream, block):
            with stream:
                logits = logits_module(block.select(*logits_module.in_keys)).get(logits_key)
            # What would make the seed's own multinomial raise (a NaN or +inf logit; the max is either
            # then), caught before the shared distribution, in one reduction.
            if not logits.max() < float("inf"):
                raise ValueError(f"its policy's logits are not finite: {logits.flatten()[:3].tolist()}…")
            return logits

        def draw(stream, probs):
            with stream:  # Categorical.sample's draw, on this seed's rows alone
                return torch.multinomial(probs.reshape(-1, probs.shape[-1]), 1, True).T.reshape(probs.shape[:-1])

        logits = [
            self._isolated(k, seed_logits, module, stream, block)
            for k, (module, stream, block) in enumerate(zip(self.logits_modules, self.streams, blocks))
        ]
        healthy = self._first_healthy(logits)
        tensordict.set(logits_key, torch.cat([torch.zeros_like(healthy) if out is None else out for out in logits]))
        dist = distribution.get_dist(tensordict)
        actions = [
            self._isolated(k, draw, stream, probs)
            for k, (stream, probs) in enumerate(zip(self.streams, dist.probs.split(size)))
        ]
        self._first_healthy(actions)
        action = torch.cat([self._first_valid(blocks[k]) if a is None else a for k, a in enumerate(actions)])
        log_prob = dist.log_prob(action)
        for k in self.failed:  # zeros, as the other keys of a failed seed's block
            log_prob[k * size : (k + 1) * size] = 0
            tensordict.get(logits_key)[k * size : (k + 1) * size] = 0
        action_key, log_prob_key = distribution.out_keys
        tensordict.set(action_key, action)
        tensordict.set(log_prob_key, log_prob)
        return tensordict


def stage_checkpoint(directory: Path, state: dict, latest_only: dict) -> None:
    """A seed's state for the next commit: written beside latest.pt, which it replaces only then."""
    directory.mkdir(parents=True, exist_ok=True)
    _atomic_save({**state, **latest_only}, directory / STAGED)


def commit_checkpoints(run_dir: Path, seed_dirs: Sequence[Path], states: Sequence[dict], iteration: int) -> None:
    """Every seed's checkpoint of ``iteration`` (already staged), made their latest.pt together:
    the commit file is the point of no return, written after every seed's staged file and before
    any replaces its latest.pt (a resume completes what a kill left half done: :func:`recover`)."""
    (run_dir / CHECKPOINTS).mkdir(parents=True, exist_ok=True)
    write_json_atomic(run_dir / CHECKPOINTS / COMMIT, {"iteration": iteration, "seeds": [d.name for d in seed_dirs]})
    for seed_dir, state in zip(seed_dirs, states):
        _complete(seed_dir / CHECKPOINTS, state, iteration)


def _complete(directory: Path, state: dict, iteration: int) -> None:
    staged = directory / STAGED
    if staged.is_file():
        staged.replace(directory / LATEST_CHECKPOINT)
    if not iteration_file(directory, iteration).is_file():
        _atomic_save(state, iteration_file(directory, iteration))


def committed_iteration(run_dir: Path) -> int | None:
    path = run_dir / CHECKPOINTS / COMMIT
    return json.loads(path.read_text())["iteration"] if path.is_file() else None


def recover(run_dir: Path, seed_dirs: Sequence[Path]) -> None:
    """After a kill: a seed's staged checkpoint of the committed iteration becomes its latest.pt
    (the commit was made), any other staged one is dropped (it was not)."""
    committed = committed_iteration(run_dir)
    for seed_dir in seed_dirs:
        directory = seed_dir / CHECKPOINTS
        staged = directory / STAGED
        if not staged.is_file():
            continue
        state = load_checkpoint(staged)
        if committed is not None and state["iteration"] == committed:
            _complete(directory, {k: v for k, v in state.items() if k != "replay"}, committed)
        else:
            staged.unlink()
