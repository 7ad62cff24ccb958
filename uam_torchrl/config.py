"""Typed schemas of the Hydra experiment (`run.py`), registered in Hydra's ConfigStore.

Each group of `conf/` (env, obs, algo, train, logger) is merged onto its dataclass here, so a
mistyped key fails at start with the key's name, and impossible values fail with the field's name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from uam_torchrl.env.config import EnvConfig, check_choice, check_int, check_number

ACTORS = ("commnet", "hybrid", "mlp", "random", "greedy", "q_network")
CRITICS = ("centralized", "independent", "none")
REWARD_MODES = ("team", "individual")


@dataclass
class AlgoConfig:
    """One algorithm: which actor, which critic, and the TD actor-critic hyper-parameters (Table IV)."""

    name: str = MISSING
    actor: str = "commnet"  # commnet | hybrid | mlp | random | greedy | q_network
    critic: str = "centralized"  # centralized V(s) | independent V_j(o_j) | none
    reward: str = "team"  # team: every agent learns from the mean of the agents' rewards; individual: its own
    gamma: float = 0.98
    lr_actor: float = 1e-2
    lr_critic: float = 2.5e-3
    entropy_coeff: float = 0.0
    # TD actor-critic: standardise δ over each mini-batch before the actor's step (the critic still
    # fits the raw target), as PPO implementations do; a stabiliser, not in the paper.
    normalize_advantage: bool = False
    # TD actor-critic target: 0 is TD(0), the paper's δ = r + γV(s') − V(s); λ > 0 stores TD(λ)
    # returns (TorchRL's TDLambdaEstimator over each collected episode, with the critic of that
    # moment) beside each transition, so a replayed mini-batch learns from r_t … r_T, not r_t alone.
    td_lambda: float = 0.0
    # Off-policy correction of Algorithm 1's replayed actor step: weight δ·∇log π(a|o) by
    # min(clip, π(a|o) / μ(a|o)), μ the policy that acted (truncated importance sampling, as ACER
    # and V-trace do). None is the paper's step, which keeps pushing down the logit of a replayed
    # action long after π gives it no probability: the policy collapses to one action.
    importance_weight_clip: Optional[float] = None
    critic_coeff: float = 1.0
    max_grad_norm: float = 10.0
    hidden: int = 64
    critic_hidden: int = 256
    comm_steps: int = 2
    comm_range_m: Optional[float] = None  # None: everyone talks to everyone, as the paper
    # The paper's Algorithm 1 draws mini-batches from a replay buffer; off by default (see docs).
    replay: bool = False
    replay_size: int = 50_000
    replay_batch_size: int = 32
    updates_per_batch: int = 1
    # Algorithm 1's schedule: after each finished episode, this many gradient steps (J = 10 in the
    # paper: one per UAM), each on a mini-batch from the replay; a batch of num_envs parallel episodes
    # gets num_envs × this many. None: updates_per_batch steps per batch.
    updates_per_episode: Optional[int] = None
    # DQN (Table IV): ε from 0.275 to 0.01, falling 5e-5 per update step; soft target updates.
    epsilon_init: float = 0.275
    epsilon_end: float = 0.01
    epsilon_decay: float = 5e-5
    target_tau: float = 0.005
    # PPO (commnet_mappo): clipped surrogate over GAE advantages, ppo_epochs passes over the batch.
    clip_epsilon: float = 0.2
    gae_lambda: float = 0.95
    ppo_epochs: int = 4
    minibatches: int = 1  # gradient steps per collected batch and epoch (PPO, on-policy TD actor-critic)

    def validate(self) -> None:
        check_choice("algo.actor", self.actor, ACTORS)
        check_choice("algo.critic", self.critic, CRITICS)
        check_choice("algo.reward", self.reward, REWARD_MODES)
        if not 0 <= self.gamma <= 1:
            raise ValueError(f"algo.gamma = {self.gamma!r} is not allowed; expected a number in [0, 1]")
        for name in ("lr_actor", "lr_critic", "max_grad_norm"):
            check_number(f"algo.{name}", getattr(self, name), low=0.0)
        for name in ("entropy_coeff", "critic_coeff"):
            check_number(f"algo.{name}", getattr(self, name), low=0.0, strict=False)
        for name in ("hidden", "critic_hidden", "replay_size", "replay_batch_size", "updates_per_batch"):
            check_int(f"algo.{name}", getattr(self, name), low=1)
        check_int("algo.comm_steps", self.comm_steps, low=0)
        if self.updates_per_episode is not None:
            check_int("algo.updates_per_episode", self.updates_per_episode, low=1)
            if not self.replay:
                raise ValueError(
                    f"algo.updates_per_episode = {self.updates_per_episode!r} needs algo.replay = true "
                    "(Algorithm 1 draws its mini-batches from the replay); set updates_per_episode=null"
                )
        if self.comm_range_m is not None:
            check_number("algo.comm_range_m", self.comm_range_m, low=0.0)
        if not 0 <= self.epsilon_end <= self.epsilon_init <= 1:
            raise ValueError(
                f"algo.epsilon_init = {self.epsilon_init!r}, algo.epsilon_end = {self.epsilon_end!r} "
                "are not allowed; expected 0 <= epsilon_end <= epsilon_init <= 1"
            )
        for name in ("epsilon_decay", "target_tau", "clip_epsilon"):
            check_number(f"algo.{name}", getattr(self, name), low=0.0)
        if self.importance_weight_clip is not None:
            check_number("algo.importance_weight_clip", self.importance_weight_clip, low=0.0)
        if not 0 <= self.td_lambda <= 1:
            raise ValueError(f"algo.td_lambda = {self.td_lambda!r} is not allowed; expected a number in [0, 1]")
        if not 0 <= self.gae_lambda <= 1:
            raise ValueError(f"algo.gae_lambda = {self.gae_lambda!r} is not allowed; expected a number in [0, 1]")
        for name in ("ppo_epochs", "minibatches"):
            check_int(f"algo.{name}", getattr(self, name), low=1)
        if self.actor not in ("random", "greedy", "q_network") and self.critic == "none":
            raise ValueError(
                f"algo.critic = 'none' is not allowed with algo.actor = {self.actor!r}: a learning actor needs a critic"
            )


@dataclass
class TrainConfig:
    episodes: int = 5_500  # the paper's training epochs, one episode each
    num_envs: int = 64  # episodes collected in parallel per iteration
    checkpoint_every: int = 10  # iterations between checkpoints (and one at the end)
    # Evaluate, instead of the last iterate, the checkpoint that ends the best `keep_best`-iteration
    # window of training services (windows end at keep_best, 2·keep_best, …): chosen from
    # train_log.csv alone, no evaluation episode is looked at. None: the last iterate.
    keep_best: Optional[int] = None

    def validate(self) -> None:
        check_int("train.episodes", self.episodes, low=0)
        check_int("train.num_envs", self.num_envs, low=1)
        check_int("train.checkpoint_every", self.checkpoint_every, low=1)
        if self.keep_best is not None:
            check_int("train.keep_best", self.keep_best, low=1)
            if self.keep_best % self.checkpoint_every:
                raise ValueError(
                    f"train.keep_best = {self.keep_best} is not allowed with train.checkpoint_every = "
                    f"{self.checkpoint_every}: every window must end on a checkpoint; expected a "
                    f"multiple of {self.checkpoint_every}"
                )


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

    def validate(self) -> None:
        self.env.validate()
        self.algo.validate()
        self.train.validate()
        self.eval.validate()
        self.logger.validate()
        if self.threads is not None:
            check_int("threads", self.threads, low=1)
        check_device(self.device)
        if self.label is not None and not str(self.label).strip():
            raise ValueError(f"label = {self.label!r} is not allowed; expected a non-empty name or null")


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
    """The whole run's schema (conf/config.yaml starts from it) and each group's, by group name."""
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


def to_run_config(cfg: DictConfig | dict) -> RunConfig:
    """Typed, validated RunConfig from a Hydra/OmegaConf config."""
    schema = OmegaConf.structured(RunConfig)
    merged = OmegaConf.merge(schema, cfg)
    run = OmegaConf.to_object(merged)
    run.validate()
    return run
