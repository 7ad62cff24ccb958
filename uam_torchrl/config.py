"""Typed schemas of the Hydra experiment (`run.py`), registered in Hydra's ConfigStore.

Each group of `conf/` (env, obs, algo, train, logger) is merged onto its dataclass here, so a
mistyped key fails at start with the key's name, and impossible values fail with the field's name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from uam_torchrl.env.config import EnvConfig, check_choice, check_int, check_number

REWARD_MODES = ("team", "individual")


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


@dataclass
class TDActorCriticConfig(ActorCriticTrainerConfig):
    """The paper's TD actor-critic (Sec. IV-C, Table IV) with Algorithm 1's schedule and the fewest
    stabilisers that make it learn (docs/results.md): truncated importance weights on the replayed
    actor step and an actor learning rate of 1e-4. ``algo=commnet_ctde_literal`` is the paper read
    literally (lr 1e-2, no importance weights)."""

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


@dataclass
class DQNConfig(TrainerConfig):
    """Independent DQN (Table IV): ε from 0.275 to 0.01, falling 5e-5 per update step; a replay of
    5e4 transitions, mini-batches of 32; soft target updates."""

    on_policy: ClassVar[bool] = False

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


@dataclass
class NoTrainerConfig(_Choice):
    """Nothing is learned (Monte Carlo, the greedy dispatcher). An experiment that sweeps learners
    and baselines together may set learner keys (``trainer.entropy_coeff``): a baseline ignores
    them, but a key no trainer has is still refused."""

    trainable: ClassVar[bool] = False
    on_policy: ClassVar[bool] = False

    name: str = "none"


# --- actor: the decentralized policy network (or a fixed rule) ---------------------------------------


@dataclass
class ActorConfig:
    learnable: ClassVar[bool] = True
    uses_position: ClassVar[bool] = False  # reads ("agents", "info", "position_m") beside the observation

    name: str = MISSING
    hidden: int = 64  # Table IV

    def validate(self) -> None:
        check_int("actor.hidden", self.hidden, low=1)


@dataclass
class CommNetActorConfig(ActorConfig):
    """Agents talk by averaging hidden states (paper Sec. IV-B)."""

    name: str = "commnet"
    comm_steps: int = 2
    comm_range_m: Optional[float] = None  # None: everyone talks to everyone, as the paper

    @property
    def uses_position(self) -> bool:
        return self.comm_range_m is not None

    def validate(self) -> None:
        super().validate()
        check_int("actor.comm_steps", self.comm_steps, low=0)
        if self.comm_range_m is not None:
            check_number("actor.comm_range_m", self.comm_range_m, low=0.0)


@dataclass
class HybridActorConfig(ActorConfig):
    """Half CommNet, half MLP actors (the paper's Hybrid baseline)."""

    name: str = "hybrid"
    comm_steps: int = 2

    def validate(self) -> None:
        super().validate()
        check_int("actor.comm_steps", self.comm_steps, low=0)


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


@dataclass
class RandomActorConfig(_Choice):
    """Uniformly random valid actions (the paper's Monte Carlo baseline)."""

    learnable: ClassVar[bool] = False
    name: str = "random"


@dataclass
class GreedyActorConfig(_Choice):
    """The rule-based dispatcher (beyond the paper; uam_torchrl/algorithms/greedy.py)."""

    learnable: ClassVar[bool] = False
    name: str = "greedy"
    soc_threshold: float = 0.5  # charge on the pad while the battery is below this fraction

    def validate(self) -> None:
        check_number("actor.soc_threshold", self.soc_threshold, low=0.0, strict=False, high=1.0)


# --- critic: the value network of an actor-critic ----------------------------------------------------


@dataclass
class CriticConfig:
    name: str = MISSING
    hidden: int = 256  # Table IV
    depth: int = 2  # hidden layers

    def validate(self) -> None:
        check_int("critic.hidden", self.hidden, low=1)
        check_int("critic.depth", self.depth, low=0)


@dataclass
class CentralizedCriticConfig(CriticConfig):
    """One V(s) on the global state for the whole team (CTDE)."""

    name: str = "centralized"


@dataclass
class IndependentCriticConfig(CriticConfig):
    """One V_j(o_j) per agent on its own observation, parameters not shared (IAC)."""

    name: str = "independent"


@dataclass
class NoCriticConfig(_Choice):
    name: str = "none"


def _by_name(*schemas) -> dict[str, type]:
    return {schema.name: schema for schema in schemas}


# The registry of components: group -> choice -> schema. Hydra offers these choices (trainer=ppo),
# the algorithms build from them (uam_torchrl.algorithms.TRAINERS), the report asks them.
COMPONENTS: dict[str, dict[str, type]] = {
    "trainer": _by_name(TDActorCriticConfig, PPOConfig, DQNConfig, NoTrainerConfig),
    "actor": _by_name(CommNetActorConfig, HybridActorConfig, MLPActorConfig, RandomActorConfig, GreedyActorConfig),
    "critic": _by_name(CentralizedCriticConfig, IndependentCriticConfig, NoCriticConfig),
}
# Every key some trainer has: trainer=none accepts (and ignores) exactly these.
LEARNER_KEYS = frozenset(key for schema in COMPONENTS["trainer"].values() for key in schema.__dataclass_fields__)


def component_schema(group: str, name) -> type:
    """The schema of ``group``'s choice ``name`` (a clear error naming the allowed choices)."""
    choices = COMPONENTS[group]
    if name not in choices:
        raise ValueError(f"{group}.name = {name!r} is not allowed; expected one of {tuple(choices)}")
    return choices[name]


def is_trainable(trainer_name: str) -> bool:
    return component_schema("trainer", trainer_name).trainable


@dataclass
class AlgoConfig:
    """The algorithm's name: a preset (conf/algo/<name>.yaml) picks a trainer, an actor and a
    critic; runs, directories and the report's rows carry its name."""

    name: str = MISSING


@dataclass
class Components:
    """One algorithm's three parts (the default is the proposed method, commnet_ctde)."""

    trainer: Any = field(default_factory=TDActorCriticConfig)
    actor: Any = field(default_factory=CommNetActorConfig)
    critic: Any = field(default_factory=CentralizedCriticConfig)

    def validate(self) -> None:
        check_components(self.trainer, self.actor, self.critic)


def check_components(trainer, actor, critic) -> None:
    """Each part's values, and whether the three fit together."""
    for group, part in (("trainer", trainer), ("actor", actor), ("critic", critic)):
        if type(part) is not component_schema(group, getattr(part, "name", None)):
            raise TypeError(f"{group} = {part!r} is not a {group} config; expected one of {tuple(COMPONENTS[group])}")
        part.validate()
    if not trainer.trainable:
        if actor.learnable:
            raise ValueError(
                f"actor = {actor.name!r} with trainer = 'none' is not allowed: an untrained network; "
                "expected a fixed actor (random, greedy) or a trainer (td_ac, ppo, dqn)"
            )
        if critic.name != "none":
            raise ValueError(f"critic = {critic.name!r} with trainer = 'none' is not allowed: expected critic=none")
        return
    if not actor.learnable:
        raise ValueError(
            f"actor = {actor.name!r} with trainer = {trainer.name!r} is not allowed: it has nothing to learn; "
            "expected trainer=none, or a network actor (commnet, hybrid, mlp)"
        )
    if isinstance(trainer, DQNConfig):
        if critic.name != "none":
            raise ValueError(
                f"critic = {critic.name!r} with trainer = 'dqn' is not allowed: DQN learns Q-values "
                "with its actor's network; expected critic=none"
            )
    elif critic.name == "none":
        raise ValueError(
            f"critic = 'none' with trainer = {trainer.name!r} is not allowed: an actor-critic needs a "
            "critic; expected critic=centralized or critic=independent"
        )


@dataclass
class TrainConfig:
    episodes: int = 5_500  # the paper's training epochs, one episode each
    num_envs: int = 64  # episodes collected in parallel per iteration
    checkpoint_every: int = 10  # iterations between checkpoints (and one at the end)
    # Evaluate, instead of the last iterate, the best of the checkpoints at keep_best, 2·keep_best, …
    # None: the last iterate. Best by `keep_best_by`: "training", the checkpoint that ends the best
    # keep_best-iteration window of training services (train_log.csv alone); "validation", the one
    # whose policy serves most on validation episodes: eval's episodes and exploration on their own
    # seed, `validation_seed` (never eval.seed, so the evaluation stays held out).
    keep_best: Optional[int] = None
    keep_best_by: str = "training"
    validation_seed: int = 1
    validation_episodes: Optional[int] = None  # None: eval.episodes

    def validate(self) -> None:
        check_int("train.episodes", self.episodes, low=0)
        check_int("train.num_envs", self.num_envs, low=1)
        check_int("train.checkpoint_every", self.checkpoint_every, low=1)
        check_choice("train.keep_best_by", self.keep_best_by, KEEP_BEST_BY)
        check_int("train.validation_seed", self.validation_seed, low=0)
        if self.validation_episodes is not None:
            check_int("train.validation_episodes", self.validation_episodes, low=1)
        if self.keep_best_by == "validation" and self.keep_best is None:
            raise ValueError(
                "train.keep_best_by = 'validation' is not allowed with train.keep_best = null: there are "
                "no checkpoints to choose from; expected train.keep_best=<a multiple of train.checkpoint_every>"
            )
        if self.keep_best is not None:
            check_int("train.keep_best", self.keep_best, low=1)
            if self.keep_best % self.checkpoint_every:
                raise ValueError(
                    f"train.keep_best = {self.keep_best} is not allowed with train.checkpoint_every = "
                    f"{self.checkpoint_every}: every window must end on a checkpoint; expected a "
                    f"multiple of {self.checkpoint_every}"
                )


KEEP_BEST_BY = ("training", "validation")
WANDB_MODES = ("offline", "online")


@dataclass
class LoggerConfig:
    """CSV is always written (dashboards are rebuilt from it); the others are optional."""

    tensorboard: bool = False
    wandb: bool = False
    wandb_mode: str = "offline"
    project: str = "uam_torchrl"

    def validate(self) -> None:
        check_choice("logger.wandb_mode", self.wandb_mode, WANDB_MODES)
        if not str(self.project).strip():
            raise ValueError(f"logger.project = {self.project!r} is not allowed; expected a non-empty name")


EVAL_EXPLORATION = ("deterministic", "random")


@dataclass
class EvalConfig:
    episodes: int = 100
    seed: int = 2023  # evaluation episodes use their own seeds, apart from training's
    num_envs: int = 100  # evaluation episodes run in parallel (at most `episodes`)
    # TorchRL's exploration type during evaluation: "deterministic" takes each policy's most likely
    # valid action (the paper's inference), "random" samples it as in training (DQN: ε-greedy).
    exploration: str = "deterministic"
    # Evaluation episode 0 as a GIF beside metrics.json (eval_episode0.gif, the dashboard shows it).
    video: bool = True

    def validate(self) -> None:
        check_int("eval.episodes", self.episodes, low=1)
        if not isinstance(self.video, bool):
            raise ValueError(f"eval.video = {self.video!r} is not allowed; expected true or false")
        check_int("eval.num_envs", self.num_envs, low=1)
        if self.exploration not in EVAL_EXPLORATION:
            raise ValueError(
                f"eval.exploration = {self.exploration!r} is not allowed; expected one of {sorted(EVAL_EXPLORATION)}"
            )


@dataclass
class RunConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    # One schema per choice (COMPONENTS): filled by the algo preset's defaults list or trainer=/actor=/critic=.
    trainer: Any = MISSING
    actor: Any = MISSING
    critic: Any = MISSING
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    device: str = "cpu"
    resume: Optional[str] = None  # a run directory to continue
    # The name reports give this run's setting (default: the algorithm's); sweeps that change more
    # than the algorithm (conf/experiment/paper_extended.yaml) set it, so settings never mix in a table.
    label: Optional[str] = None
    threads: Optional[int] = None  # torch intra-op threads; set 1 when a launcher runs jobs side by side

    @property
    def components(self) -> Components:
        return Components(trainer=self.trainer, actor=self.actor, critic=self.critic)

    def validate(self) -> None:
        self.env.validate()
        if not str(self.algo.name).strip():
            raise ValueError(f"algo.name = {self.algo.name!r} is not allowed; expected a non-empty name")
        check_components(self.trainer, self.actor, self.critic)
        self.train.validate()
        self.eval.validate()
        self.logger.validate()
        if self.threads is not None:
            check_int("threads", self.threads, low=1)
        check_device(self.device)
        if self.label is not None and not str(self.label).strip():
            raise ValueError(f"label = {self.label!r} is not allowed; expected a non-empty name or null")

    def validate_training(self) -> None:
        """What only a run that trains must hold (an evaluation of its checkpoint may set any eval.seed)."""
        if self.train.keep_best_by == "validation" and self.train.validation_seed == self.eval.seed:
            raise ValueError(
                f"train.validation_seed = {self.train.validation_seed} is not allowed: it is eval.seed, the "
                "held-out evaluation episodes; expected another seed"
            )


def check_device(device: str) -> None:
    """A torch device this machine has: "cpu", "cuda" / "cuda:<k>" with CUDA present, or "mps"."""
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(
            f"device = {device!r} is not allowed; expected 'cpu', 'cuda', 'cuda:<index>' or 'mps'"
        ) from None
    if parsed.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"device = {device!r} is not allowed here: this torch ({torch.__version__}) sees no CUDA "
                "device; use device=cpu, or install a CUDA build of torch"
            )
        if parsed.index is not None and parsed.index >= torch.cuda.device_count():
            raise ValueError(
                f"device = {device!r} is not allowed: there are {torch.cuda.device_count()} CUDA "
                f"devices (0..{torch.cuda.device_count() - 1})"
            )
    elif parsed.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device = {device!r} is not allowed here: MPS is not available; use device=cpu")
    elif parsed.type not in ("cpu", "cuda", "mps"):
        raise ValueError(f"device = {device!r} is not allowed; expected 'cpu', 'cuda', 'cuda:<index>' or 'mps'")


def register_configs() -> None:
    """The whole run's schema (conf/config.yaml starts from it), each group's, and every component
    as a group choice (trainer=ppo, actor=hybrid, critic=independent): the dataclasses are the
    defaults, conf/ holds only what a preset changes."""
    cs = ConfigStore.instance()
    cs.store(name="run_schema", node=RunConfig)
    for group, schema in (
        ("env", EnvConfig),
        ("algo", AlgoConfig),
        ("train", TrainConfig),
        ("logger", LoggerConfig),
        ("eval", EvalConfig),
    ):
        cs.store(group=group, name="schema", node=schema)
    for group, choices in COMPONENTS.items():
        for name, schema in choices.items():
            # trainer=none takes any learner's key (ignored; see NoTrainerConfig), so untyped here.
            cs.store(group=group, name=name, node={"name": name} if schema is NoTrainerConfig else schema)


def _component(group: str, node) -> Any:
    """``node`` (a mapping with ``name``) as its choice's typed, unvalidated config."""
    values = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node
    if not isinstance(values, dict):
        raise ValueError(f"{group} is missing: pick one with {group}=<choice> (one of {tuple(COMPONENTS[group])})")
    schema = component_schema(group, values.get("name"))
    if schema is NoTrainerConfig:
        unknown = sorted(set(values) - LEARNER_KEYS)
        if unknown:
            raise ValueError(
                f"trainer.{unknown[0]} is not allowed: no trainer has it (trainer=none ignores only learner keys)"
            )
        return NoTrainerConfig()
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), values))


def to_run_config(cfg: DictConfig | dict) -> RunConfig:
    """Typed, validated RunConfig from a Hydra/OmegaConf config (a config saved before the trainer /
    actor / critic groups is read as the run it was: uam_torchrl.legacy)."""
    from uam_torchrl.legacy import upgrade_config

    container = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    container = upgrade_config(container)
    parts = {group: container.get(group) for group in COMPONENTS}
    container.update(dict.fromkeys(COMPONENTS))  # typed per choice below, not by RunConfig's Any
    schema = OmegaConf.structured(RunConfig)
    run = OmegaConf.to_object(OmegaConf.merge(schema, container))
    for group, node in parts.items():
        setattr(run, group, _component(group, node))
    run.validate()
    return run
