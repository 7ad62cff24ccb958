"""The components an algorithm is made of, one registry for all of them: trainers (how the actors
and the critic learn), actors (the decentralized policy network, or a fixed rule) and critics.

Each choice is a dataclass schema registered once, with ``@register(group, build="module:name")``
on the schema itself: Hydra offers it as a group choice (``trainer=ppo``, ``actor=hybrid``), the
run validates it, and ``build(group, config, ...)`` imports its builder only when a run builds it
(so this module, and composing a config, need no torch). A builder takes the choice's config and
the env (a trainer: the three configs and the env) and returns:
- trainer: an ``uam_torchrl.algorithms.Algorithm``;
- actor: a network of logits per agent and action (learnable actors), or the policy itself as a
  TensorDictModule (fixed actors: ``learnable = False``);
- critic: a TensorDictModule writing V per agent.
What fits with what is declared on the schemas (``trainable``, ``needs_critic``, ``learnable``) and
checked by ``check_components``. Adding an actor: its module with a builder, and its schema here
under ``@register("actor", build=...)`` (docs/training.md, "Adding a component").
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Optional

from omegaconf import MISSING

from uam_torchrl.env.config import check_choice, check_int, check_number

GROUPS = ("trainer", "actor", "critic")
REWARD_MODES = ("team", "individual")


@dataclass(frozen=True)
class Registered:
    schema: type
    builder: Optional[str]  # "package.module:callable", imported when built; None: nothing to build


# group -> choice name -> its schema and builder, in the order they are registered
REGISTRY: dict[str, dict[str, Registered]] = {group: {} for group in GROUPS}


def register(group: str, *, build: Optional[str]) -> Callable[[type], type]:
    """Class decorator: ``schema`` (a dataclass whose ``name`` default is the choice's name) is the
    choice of ``group`` that ``build`` (``"module:callable"``) builds."""

    def add(schema: type) -> type:
        name = schema.__dataclass_fields__["name"].default
        if group not in REGISTRY or not isinstance(name, str) or name in REGISTRY[group]:
            raise ValueError(f"cannot register {schema.__name__} as {group} {name!r}: unknown group or taken name")
        REGISTRY[group][name] = Registered(schema, build)
        return schema

    return add


def choices(group: str) -> tuple[str, ...]:
    """The registered choices of ``group``, in registration order."""
    return tuple(REGISTRY[group])


def component_schema(group: str, name) -> type:
    """The schema of ``group``'s choice ``name`` (a clear error naming the allowed choices)."""
    if name not in REGISTRY[group]:
        raise ValueError(f"{group}.name = {name!r} is not allowed; expected one of {choices(group)}")
    return REGISTRY[group][name].schema


def builder(group: str, name: str) -> Callable:
    """What builds ``group``'s choice ``name``, imported now."""
    component_schema(group, name)
    target = REGISTRY[group][name].builder
    if target is None:
        raise ValueError(f"{group} = {name!r} has nothing to build")
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def build(group: str, config, env):
    """An actor's or a critic's ``config`` (a registered schema's instance) built on ``env``."""
    return builder(group, config.name)(config, env)


def is_trainable(trainer_name: str) -> bool:
    return component_schema("trainer", trainer_name).trainable


@dataclass
class _Choice:
    """A group's choice that has no values to check (trainer=none, actor=random, critic=none)."""

    name: str = MISSING

    def validate(self) -> None:
        pass


# --- trainer: how the actors (and the critic) learn -------------------------------------------------


@dataclass
class TrainerConfig:
    """What every learner has. ``trainable`` / ``on_policy`` tell the training loop, the report and
    the benchmarks what a trainer does; nothing else decides it."""

    trainable: ClassVar[bool] = True
    on_policy: ClassVar[bool] = True
    needs_critic: ClassVar[bool] = True  # an actor-critic; False: critic=none (DQN, nothing trained)

    name: str = MISSING
    reward: str = "team"  # team: every agent learns from the mean of the agents' rewards; individual: its own
    gamma: float = 0.98
    lr_actor: float = 1e-4  # the actor group's network (DQN: the Q-network)
    max_grad_norm: float = 10.0

    def validate(self) -> None:
        check_choice("trainer.reward", self.reward, REWARD_MODES)
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"trainer.gamma = {self.gamma!r} is not allowed; expected a number in [0, 1]")
        for name in ("lr_actor", "max_grad_norm"):
            check_number(f"trainer.{name}", getattr(self, name), low=0.0)


@dataclass
class ActorCriticTrainerConfig(TrainerConfig):
    lr_critic: float = 2.5e-3
    entropy_coeff: float = 0.0
    critic_coeff: float = 1.0
    minibatches: int = 1  # gradient steps per collected batch and epoch (PPO, on-policy TD actor-critic)

    def validate(self) -> None:
        super().validate()
        check_number("trainer.lr_critic", self.lr_critic, low=0.0)
        for name in ("entropy_coeff", "critic_coeff"):
            check_number(f"trainer.{name}", getattr(self, name), low=0.0, strict=False)
        check_int("trainer.minibatches", self.minibatches, low=1)


@register("trainer", build="uam_torchrl.algorithms.actor_critic:TDActorCritic")
@dataclass
class TDActorCriticConfig(ActorCriticTrainerConfig):
    """The paper's TD actor-critic (Sec. IV-C, Table IV) with Algorithm 1's schedule and the fewest
    stabilisers that make it learn (docs/experiments/2026-12-16-stabilizers.md): truncated
    importance weights on the replayed actor step and an actor learning rate of 1e-4.
    ``algo=commnet_ctde_literal`` is the paper read literally (lr 1e-2, no importance weights)."""

    name: str = "td_ac"
    # Table IV: 1e-2, which collapses the policy within one iteration here.
    lr_actor: float = 1e-4
    # Standardise δ over each mini-batch before the actor's step (the critic still fits the raw
    # target), as PPO implementations do; a stabiliser, not in the paper.
    normalize_advantage: bool = False
    # 0 is TD(0), the paper's δ = r + γV(s') − V(s); λ > 0 stores TD(λ) returns (TorchRL's
    # TDLambdaEstimator over each collected episode, with the critic of that moment) beside each
    # transition, so a replayed mini-batch learns from r_t … r_T, not r_t alone.
    td_lambda: float = 0.0
    # Off-policy correction of Algorithm 1's replayed actor step: weight δ·∇log π(a|o) by
    # min(clip, π(a|o) / μ(a|o)), μ the policy that acted (truncated importance sampling, as ACER
    # and V-trace do). None is the paper's step, which keeps pushing down the logit of a replayed
    # action long after π gives it no probability: the policy collapses to one action.
    importance_weight_clip: Optional[float] = 1.0
    # Algorithm 1 draws mini-batches of |B| = 32 from a replay of 5e4 transitions; false: learn
    # on-policy from each fresh batch (updates_per_batch × minibatches steps).
    replay: bool = True
    replay_size: int = 50_000
    replay_batch_size: int = 32
    # Algorithm 1's schedule: after each finished episode, this many gradient steps, each on a
    # mini-batch from the replay; None: one per agent (J = 10 in the paper). A batch of num_envs
    # parallel episodes gets num_envs × this many.
    updates_per_episode: Optional[int] = None
    updates_per_batch: int = 1  # on-policy (replay = false) passes over each fresh batch

    @property
    def on_policy(self) -> bool:
        return not self.replay

    def validate(self) -> None:
        super().validate()
        for name in ("replay_size", "replay_batch_size", "updates_per_batch"):
            check_int(f"trainer.{name}", getattr(self, name), low=1)
        if self.updates_per_episode is not None:
            check_int("trainer.updates_per_episode", self.updates_per_episode, low=1)
            if not self.replay:
                raise ValueError(
                    f"trainer.updates_per_episode = {self.updates_per_episode!r} needs trainer.replay = true "
                    "(Algorithm 1 draws its mini-batches from the replay); set updates_per_episode=null"
                )
        if self.importance_weight_clip is not None:
            check_number("trainer.importance_weight_clip", self.importance_weight_clip, low=0.0)
        if not 0 <= self.td_lambda <= 1:
            raise ValueError(f"trainer.td_lambda = {self.td_lambda!r} is not allowed; expected a number in [0, 1]")


@register("trainer", build="uam_torchrl.algorithms.ppo:PPOActorCritic")
@dataclass
class PPOConfig(ActorCriticTrainerConfig):
    """Clipped surrogate over GAE advantages, ``ppo_epochs`` passes over each batch (beyond the paper)."""

    name: str = "ppo"
    lr_actor: float = 3e-4
    lr_critic: float = 1e-3
    entropy_coeff: float = 0.01
    minibatches: int = 4
    clip_epsilon: float = 0.2
    gae_lambda: float = 0.95
    ppo_epochs: int = 4

    def validate(self) -> None:
        super().validate()
        check_number("trainer.clip_epsilon", self.clip_epsilon, low=0.0)
        if not 0 <= self.gae_lambda <= 1:
            raise ValueError(f"trainer.gae_lambda = {self.gae_lambda!r} is not allowed; expected a number in [0, 1]")
        check_int("trainer.ppo_epochs", self.ppo_epochs, low=1)


@register("trainer", build="uam_torchrl.algorithms.dqn:IndependentDQN")
@dataclass
class DQNConfig(TrainerConfig):
    """Independent DQN (Table IV): ε from 0.275 to 0.01, falling 5e-5 per update step; a replay of
    5e4 transitions, mini-batches of 32; soft target updates."""

    on_policy: ClassVar[bool] = False
    needs_critic: ClassVar[bool] = False  # its Q-values come from the actor's network

    name: str = "dqn"
    reward: str = "individual"  # each agent's own Q-network learns from its own reward
    lr_actor: float = 1e-3  # the Q-networks' rate (Table IV)
    # Table IV's replay; updates_per_batch gradient steps on it per collected batch.
    replay_size: int = 50_000
    replay_batch_size: int = 32
    updates_per_batch: int = 100
    # Table IV's ε-greedy: from epsilon_init, minus epsilon_decay per update step, down to epsilon_end.
    epsilon_init: float = 0.275
    epsilon_end: float = 0.01
    epsilon_decay: float = 5e-5
    target_tau: float = 0.005  # soft (Polyak) update of the target networks per step

    def validate(self) -> None:
        super().validate()
        for name in ("replay_size", "replay_batch_size", "updates_per_batch"):
            check_int(f"trainer.{name}", getattr(self, name), low=1)
        if not 0 <= self.epsilon_end <= self.epsilon_init <= 1:
            raise ValueError(
                f"trainer.epsilon_init = {self.epsilon_init!r}, trainer.epsilon_end = {self.epsilon_end!r} "
                "are not allowed; expected 0 <= epsilon_end <= epsilon_init <= 1"
            )
        for name in ("epsilon_decay", "target_tau"):
            check_number(f"trainer.{name}", getattr(self, name), low=0.0)


@register("trainer", build="uam_torchrl.algorithms.fixed:FixedPolicy")
@dataclass
class NoTrainerConfig(_Choice):
    """Nothing is learned (Monte Carlo, the greedy dispatcher). An experiment that sweeps learners
    and baselines together may set learner keys (``trainer.entropy_coeff``): a baseline ignores
    them, but a key no trainer has is still refused."""

    trainable: ClassVar[bool] = False
    on_policy: ClassVar[bool] = False
    needs_critic: ClassVar[bool] = False

    name: str = "none"


# --- actor: the decentralized policy network (or a fixed rule) ---------------------------------------


@dataclass
class ActorConfig:
    learnable: ClassVar[bool] = True
    uses_position: ClassVar[bool] = False  # reads ("agents", "info", "position_m") beside the observation

    name: str = MISSING
    hidden: int = 64  # Table IV
    # Beyond the paper: a dispatch rule on the actor's own inputs that the actor starts from and
    # learns corrections to (models/prior.py), with ``prior_logit`` β added to the rule's action's
    # logit. At the start the most likely action is the rule's, and β = 4 samples it with
    # probability 0.85 among 11 valid actions, 0.98 among 2. None: the paper's actor.
    prior: Optional[str] = None
    prior_logit: float = 4.0

    def validate(self) -> None:
        check_int("actor.hidden", self.hidden, low=1)
        if self.prior is not None:
            check_choice("actor.prior", self.prior, dispatch_rules(reads_global_state=False))
        check_number("actor.prior_logit", self.prior_logit, low=0.0)


@dataclass
class TalkingActorConfig(ActorConfig):
    """Actors whose agents (some or all) talk: CommNet's communication steps."""

    comm_steps: int = 2

    def validate(self) -> None:
        super().validate()
        check_int("actor.comm_steps", self.comm_steps, low=0)


@register("actor", build="uam_torchrl.algorithms.networks:commnet_actor")
@dataclass
class CommNetActorConfig(TalkingActorConfig):
    """Agents talk by averaging hidden states (paper Sec. IV-B)."""

    name: str = "commnet"
    comm_range_m: Optional[float] = None  # None: everyone talks to everyone, as the paper

    @property
    def uses_position(self) -> bool:
        return self.comm_range_m is not None

    def validate(self) -> None:
        super().validate()
        if self.comm_range_m is not None:
            check_number("actor.comm_range_m", self.comm_range_m, low=0.0)


@register("actor", build="uam_torchrl.algorithms.networks:hybrid_actor")
@dataclass
class HybridActorConfig(TalkingActorConfig):
    """Half CommNet, half MLP actors (the paper's Hybrid baseline)."""

    name: str = "hybrid"


@register("actor", build="uam_torchrl.algorithms.networks:mlp_actor")
@dataclass
class MLPActorConfig(ActorConfig):
    """Agents that do not talk: the DNN baseline (CommNet's depth, shared parameters); with
    share_params = false one network per agent (DQN's Q-networks)."""

    name: str = "mlp"
    depth: int = 3  # hidden layers: CommNet's encoder, comm_steps layers, decoder
    share_params: bool = True

    def validate(self) -> None:
        super().validate()
        check_int("actor.depth", self.depth, low=0)


@register("actor", build="uam_torchrl.algorithms.fixed:random_policy")
@dataclass
class RandomActorConfig(_Choice):
    """Uniformly random valid actions (the paper's Monte Carlo baseline)."""

    learnable: ClassVar[bool] = False
    name: str = "random"


@register("actor", build="uam_torchrl.algorithms.greedy:greedy_policy")
@dataclass
class GreedyActorConfig(_Choice):
    """The rule-based dispatcher (beyond the paper; uam_torchrl/algorithms/greedy.py)."""

    learnable: ClassVar[bool] = False
    # A rule that dispatches on purpose (dispatch_rules()), reading the global state no actor sees.
    dispatch_rule: ClassVar[bool] = True
    reads_global_state: ClassVar[bool] = True
    name: str = "greedy"
    soc_threshold: float = 0.5  # charge on the pad while the battery is below this fraction

    def validate(self) -> None:
        check_number("actor.soc_threshold", self.soc_threshold, low=0.0, strict=False, high=1.0)


@register("actor", build="uam_torchrl.algorithms.greedy:greedy_local_policy")
@dataclass
class LocalGreedyActorConfig(GreedyActorConfig):
    """Greedy's rules on an actor's observation alone (beyond the paper): the like-for-like reference."""

    reads_global_state: ClassVar[bool] = False
    name: str = "greedy_local"


@register("actor", build="uam_torchrl.oracle.episodes:oracle_plan_actor")
@dataclass
class OraclePlanActorConfig(_Choice):
    """The perfect-information plan (uam_torchrl.oracle): an integer solution of the bound's model
    for each evaluation episode, flown step by step. It is given every arrival of the episodes in
    advance, so it is never a like-for-like rule, a teacher or a reference (not a dispatch rule). It
    plans for the evaluation its ``eval_*`` name (the preset takes the run's ``eval``), on first use."""

    learnable: ClassVar[bool] = False
    uses_future_information: ClassVar[bool] = True
    name: str = "oracle_plan"
    eval_seed: int = 2023
    eval_episodes: int = 100
    eval_num_envs: int = 100
    time_limit_s: float = 20.0  # HiGHS's branch and bound, per episode

    def validate(self) -> None:
        check_int("actor.eval_episodes", self.eval_episodes, low=1)
        check_int("actor.eval_num_envs", self.eval_num_envs, low=1)
        check_number("actor.time_limit_s", self.time_limit_s, low=0.0)
        if isinstance(self.eval_seed, bool) or not isinstance(self.eval_seed, int):
            raise ValueError(f"actor.eval_seed = {self.eval_seed!r} is not allowed; expected an integer")


def dispatch_rules(*, reads_global_state: bool | None = None) -> tuple[str, ...]:
    """The registered actors that are dispatch rules (fixed, acting on purpose: teachers for
    train.imitate, references for the report); with ``reads_global_state``, only those that do (True)
    or do not (False) read the global state."""
    return tuple(
        name
        for name, entry in REGISTRY["actor"].items()
        if getattr(entry.schema, "dispatch_rule", False)
        and reads_global_state in (None, getattr(entry.schema, "reads_global_state", False))
    )


# --- critic: the value network of an actor-critic ----------------------------------------------------


@dataclass
class CriticConfig:
    name: str = MISSING
    hidden: int = 256  # Table IV
    depth: int = 2  # hidden layers
    # Seeds trained together step as one (algorithms/stacked_td.py) only where that pays: a stacked
    # step of IAC's ten 256-wide critics costs what the seeds' own steps cost (bench/seeds_throughput.py).
    stacks: ClassVar[bool] = True

    def validate(self) -> None:
        check_int("critic.hidden", self.hidden, low=1)
        check_int("critic.depth", self.depth, low=0)


@register("critic", build="uam_torchrl.algorithms.networks:centralized_critic")
@dataclass
class CentralizedCriticConfig(CriticConfig):
    """One V(s) on the global state for the whole team (CTDE)."""

    name: str = "centralized"


@register("critic", build="uam_torchrl.algorithms.networks:independent_critic")
@dataclass
class IndependentCriticConfig(CriticConfig):
    """One V_j(o_j) per agent on its own observation, parameters not shared (IAC); with
    ``share_params`` one network for every agent, as the actors share theirs (beyond the paper)."""

    name: str = "independent"
    stacks: ClassVar[bool] = False
    # True: V(o_j), one network for all agents, each agent's value from its own observation: a
    # baseline that knows the agent's own passengers and energy, which V(s), one value for the
    # team, cannot give each agent's individual reward.
    share_params: bool = False

    def validate(self) -> None:
        super().validate()
        if not isinstance(self.share_params, bool):
            raise ValueError(f"critic.share_params = {self.share_params!r} is not allowed; expected true or false")


@register("critic", build=None)
@dataclass
class NoCriticConfig(_Choice):
    name: str = "none"


# Every key some trainer has: trainer=none accepts (and ignores) exactly these.
LEARNER_KEYS = frozenset(key for entry in REGISTRY["trainer"].values() for key in entry.schema.__dataclass_fields__)


@dataclass
class Components:
    """One algorithm's three parts (the default is the proposed method, commnet_ctde)."""

    trainer: Any = field(default_factory=TDActorCriticConfig)
    actor: Any = field(default_factory=CommNetActorConfig)
    critic: Any = field(default_factory=CentralizedCriticConfig)

    def validate(self) -> None:
        check_components(self.trainer, self.actor, self.critic)


def _names(group: str, keep: Callable[[type], bool]) -> str:
    return ", ".join(name for name, entry in REGISTRY[group].items() if keep(entry.schema))


def check_components(trainer, actor, critic) -> None:
    """Each part's values, and whether the three fit together (from what their schemas declare)."""
    for group, part in (("trainer", trainer), ("actor", actor), ("critic", critic)):
        if type(part) is not component_schema(group, getattr(part, "name", None)):
            raise TypeError(f"{group} = {part!r} is not a {group} config; expected one of {choices(group)}")
        part.validate()
    if actor.learnable and not trainer.trainable:
        raise ValueError(
            f"actor = {actor.name!r} with trainer = {trainer.name!r} is not allowed: an untrained network; "
            f"expected a fixed actor ({_names('actor', lambda s: not s.learnable)}) or a trainer "
            f"({_names('trainer', lambda s: s.trainable)})"
        )
    if trainer.trainable and not actor.learnable:
        raise ValueError(
            f"actor = {actor.name!r} with trainer = {trainer.name!r} is not allowed: it has nothing to learn; "
            f"expected trainer={_names('trainer', lambda s: not s.trainable)}, or a network actor "
            f"({_names('actor', lambda s: s.learnable)})"
        )
    if getattr(actor, "prior", None) is not None and not trainer.needs_critic:
        raise ValueError(
            f"actor.prior = {actor.prior!r} with trainer = {trainer.name!r} is not allowed: the prior adds to a "
            f"policy's logits, and {trainer.name!r} learns Q-values; expected an actor-critic trainer "
            f"({_names('trainer', lambda s: s.trainable and s.needs_critic)})"
        )
    if trainer.needs_critic and critic.name == "none":
        raise ValueError(
            f"critic = 'none' with trainer = {trainer.name!r} is not allowed: an actor-critic needs a critic; "
            f"expected critic={' or critic='.join(name for name in choices('critic') if name != 'none')}"
        )
    if not trainer.needs_critic and critic.name != "none":
        learns = "learns Q-values with its actor's network" if trainer.trainable else "trains nothing"
        raise ValueError(
            f"critic = {critic.name!r} with trainer = {trainer.name!r} is not allowed: it {learns}; "
            "expected critic=none"
        )
