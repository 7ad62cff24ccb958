"""What every algorithm offers the training loop, the evaluator and the checkpoints."""

from __future__ import annotations

import abc
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import DoneTransform

from uam_torchrl.checkpoint import plain_to_tensordict, tensordict_to_plain
from uam_torchrl.env import GROUP, UAMEnv

# Diagnostics a loss may output, logged as train/<name> beside the losses (mean over a batch's
# mini-batches): the policy's entropy; PPO's share of clipped ratios and approximate KL between the
# behaviour and the current policy (TorchRL's kl_approx, the mean of log π_old − log π); the
# critic's explained variance of its targets (``explained_variance``).
DIAGNOSTICS = {
    "entropy": "entropy",
    "clip_fraction": "clip_fraction",
    "kl_approx": "approx_kl",
    "explained_variance": "explained_variance",
    "teacher_ce": "teacher_ce",  # kickstarting's cross-entropy of the rule's actions (unweighted)
}

REPLAYED_STEPS = 32  # gradient steps whose replayed mini-batches are gathered at once (TD learners' update)

# Kickstarting (``train.imitation.kickstart``, uam_torchrl/imitation.py): each RL batch's states
# labelled with the rule's action there, and whether the mask allows it.
TEACHER_ACTION_KEY = (GROUP, "teacher_action")
TEACHER_VALID_KEY = (GROUP, "teacher_valid")


def total_loss(losses) -> torch.Tensor:
    """The sum a step descends: the actor's objective, the critic's loss and, where present, the
    entropy bonus and kickstarting's imitation term."""
    return (
        losses["loss_objective"]
        + losses["loss_critic"]
        + losses.get("loss_entropy", 0.0)
        + losses.get("loss_imitation", 0.0)
    )


def teacher_cross_entropy(teacher_log_prob: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """− mean of log π(a_rule | o_j) over the (transition, agent) pairs where the mask allows the
    rule's action (where it does not, the env carries out another: that teaches nothing)."""
    return -torch.where(valid, teacher_log_prob, 0.0).sum() / valid.sum().clamp_min(1)


def labelled_cross_entropy(log_p: torch.Tensor, labelled) -> torch.Tensor:
    """teacher_cross_entropy of the masked log-probabilities ``log_p`` (..., J, actions) at the rule's
    actions that ``labelled`` (a tensordict or dict of label_with_rule's keys) carries."""
    teacher_log_p = log_p.gather(-1, labelled.get(TEACHER_ACTION_KEY)[..., None])[..., 0]
    return teacher_cross_entropy(teacher_log_p, labelled.get(TEACHER_VALID_KEY))


class Algorithm(abc.ABC):
    """``policy`` acts in the collector (stochastic); evaluation runs it with deterministic
    exploration (the mode of the masked distribution). ``update`` learns from one collected batch.

    Built from a trainer, an actor and a critic config (``components``); ``config`` is the trainer's."""

    _policy: TensorDictModuleBase  # set by each algorithm's constructor

    def __init__(self, components, env: UAMEnv):
        self.config = components.trainer
        self.actor_config = components.actor
        self.critic_config = components.critic
        self.updates = 0  # gradient steps so far (train_log.csv's `updates`; kept in checkpoints)
        self.action_key = env.action_key
        self.reward_key = env.reward_key

    @property
    def trainable(self) -> bool:
        return self.config.trainable

    @property
    def policy(self) -> TensorDictModuleBase:
        return self._policy

    @abc.abstractmethod
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One learning step on a batch of shape (num_envs, T); returns scalars to log."""

    @classmethod
    def together(cls, algos: list[Algorithm]):
        """An update of several seeds' algorithms of this class at once (``update(batches, streams)``,
        see algorithms/stacked_td.py), or None: each seed updates on its own (uam_torchrl/seeds.py)."""
        return None

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        if state:
            raise ValueError(f"{type(self).__name__} has no state to load, got keys {sorted(state)}")

    def load_policy_state(self, state: dict) -> None:
        """Only what ``policy`` acts with, from a ``state_dict``: an evaluation on another map, whose
        global state (the critic's input) has another size, needs no more."""
        self.load_state_dict(state)

    # The rule that keeps teaching during RL (imitation.Kickstart; actor-critics' set_kickstart).
    kickstart = None

    # The replay memory is kept apart from ``state_dict``: it is large (up to 5·10⁴ transitions), so
    # only latest.pt carries it, which is what an exact resume needs (docs/training.md).
    replay = None

    def replay_state_dict(self) -> dict | None:
        return None if self.replay is None else replay_state(self.replay)

    def load_replay_state_dict(self, state: dict | None) -> None:
        if self.replay is not None and state is not None:
            load_replay_state(self.replay, state)


@dataclass(frozen=True)
class SpecSizes:
    """The sizes a network needs, read from an env's specs (any EnvBase with the agent group's
    ("agents", "observation") of shape (..., J, F), a "state" of shape (..., S) and a categorical
    ``action_key``: ``UAMEnv``, or the PettingZoo adapter wrapped back by TorchRL)."""

    num_agents: int
    obs_dim: int
    state_dim: int | None
    num_actions: int


def spec_sizes(env) -> SpecSizes:
    observation = env.observation_spec[GROUP, "observation"]
    state = env.observation_spec.get("state", None)
    return SpecSizes(
        num_agents=observation.shape[-2],
        obs_dim=observation.shape[-1],
        state_dim=None if state is None else state.shape[-1],
        num_actions=env.full_action_spec_unbatched[env.action_key].space.n,
    )


def replay_buffer(config, env: UAMEnv, *, fixed_batch: bool = True) -> TensorDictReplayBuffer:
    """The paper's replay memory: ``replay_size`` transitions, mini-batches of ``replay_batch_size``
    (or, ``fixed_batch=False``, of the size each ``sample(n)`` asks for)."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(config.replay_size, device=env.device),
        batch_size=config.replay_batch_size if fixed_batch else None,
    )


def replay_state(replay: TensorDictReplayBuffer) -> dict:
    """The stored transitions and the write position, without the unfilled rest of the storage
    (TorchRL's own state_dict saves all ``replay_size`` slots: 177 MB for 500 transitions). The
    transitions as plain tensors (``tensordict_to_plain``): a checkpoint loads without unpickling code."""
    filled = len(replay)
    return {
        "transitions": tensordict_to_plain(replay.storage[:filled].clone()) if filled else None,
        "cursor": replay._writer._cursor,
        "write_count": replay._writer._write_count,
    }


def load_replay_state(replay: TensorDictReplayBuffer, state: dict) -> None:
    """Refill ``replay`` from :func:`replay_state`: the same transitions in the same slots, and the
    next write goes where it would have gone."""
    replay.empty()
    if state["transitions"] is not None:
        transitions = plain_to_tensordict(state["transitions"])
        if len(transitions) > replay.storage.max_size:
            raise ValueError(
                f"the checkpoint's replay holds {len(transitions)} transitions, "
                f"more than trainer.replay_size = {replay.storage.max_size}"
            )
        replay.extend(transitions.to(replay.storage.device))
    replay._writer._cursor = state["cursor"]
    replay._writer._write_count = state["write_count"]


def with_agent_done(batch: TensorDictBase, reward_key) -> TensorDictBase:
    """The root done flags copied to the agent group, shaped like the reward (TorchRL's multi-agent
    convention; its DoneTransform, as on a collector's output)."""
    return DoneTransform(done_keys=["done", "terminated"], reward_key=reward_key)(batch)


def as_team_reward(batch: TensorDictBase, reward_key) -> TensorDictBase:
    """Every agent learns from the mean of the agents' rewards (one shared TD error under a team critic)."""
    reward = batch.get(("next", *reward_key))
    batch.set(("next", *reward_key), reward.mean(-2, keepdim=True).expand_as(reward))
    return batch


def minibatches(transitions: TensorDictBase, count: int):
    """``transitions`` (one batch dimension) in ``count`` random parts that together hold each once:
    an epoch of on-policy mini-batches."""
    order = torch.randperm(transitions.numel(), device=transitions.device)
    for index in order.chunk(count):
        yield transitions[index]


def explained_variance(target: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
    """1 − Var(target − V) / Var(target) of the critic's values ``value`` against the ``target`` it
    fits, over the mini-batch (dim 0) for each agent, then averaged over the agents: 1 when V
    predicts each target, 0 when it does no better than their mean, below 0 when worse. TorchRL's
    ClipPPOLoss ``explained_variance`` (the same formula and eps), as a 0-d tensor."""
    with torch.no_grad():
        residual = torch.var(target - value, correction=0, dim=0)
        total = torch.var(target, correction=0, dim=0)
        return (1.0 - residual / (total + torch.finfo(target.dtype).eps)).mean()


def mean_logs(steps_logs: list[dict[str, torch.Tensor]]) -> dict[str, float]:
    """Each logged quantity averaged over a batch's gradient steps, read from the device once."""
    if not steps_logs:
        return {}
    names = list(steps_logs[0])
    means = torch.stack([torch.stack([logs[name] for logs in steps_logs]).float().mean() for name in names])
    return dict(zip(names, means.tolist()))
