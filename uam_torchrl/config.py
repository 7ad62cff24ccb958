"""The run's typed schema (`run.py`), registered in Hydra's ConfigStore with every component.

Each group of `conf/` (env, obs, algo, train, logger, eval) is merged onto its dataclass here, and
trainer/actor/critic onto their choice's schema (uam_torchrl.components), so a mistyped key fails at
start with the key's name, and impossible values fail with the field's name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from uam_torchrl.components import (
    GROUPS,
    LEARNER_KEYS,
    REGISTRY,
    Components,
    NoTrainerConfig,
    check_components,
    choices,
    component_schema,
    dispatch_rules,
)
from uam_torchrl.env.config import EnvConfig, check_choice, check_int, check_number, keys_as_typed


@dataclass
class AlgoConfig:
    """The algorithm's name: a preset (conf/algo/<name>.yaml) picks a trainer, an actor and a
    critic; runs, directories and the report's rows carry its name."""

    name: str = MISSING


@dataclass
class ImitationConfig:
    """The imitation phase before RL (``train.imitate=<rule>``; uam_torchrl/imitation.py): DAgger
    rounds of ``train.num_envs`` episodes each, the rule acting in round 0 and the learner (sampled)
    after, every visited state labelled with the rule's action; after each round ``updates`` Adam
    steps of ``batch_size`` transitions over all the states so far."""

    rounds: int = 4
    updates: int = 250  # per round
    batch_size: int = 512  # transitions (each with every agent) per step
    lr: float = 1e-3  # the actor's Adam during imitation (RL then starts its own optimizer state)
    # The critic fits the discounted returns of the rounds' episodes meanwhile, so RL does not start
    # from a critic that knows nothing of the imitated policy.
    critic: bool = True
    # Kickstarting (Schmitt et al. 2018) during RL: the actor's loss also holds kickstart × the
    # cross-entropy of the rule's actions on each RL batch's states, the weight falling linearly to 0
    # over the first kickstart_iterations RL iterations, then RL alone. 0: RL alone after imitation.
    kickstart: float = 0.0
    kickstart_iterations: int = 100

    def validate(self) -> None:
        for name in ("rounds", "updates", "batch_size", "kickstart_iterations"):
            check_int(f"train.imitation.{name}", getattr(self, name), low=1)
        check_number("train.imitation.lr", self.lr, low=0.0)
        check_number("train.imitation.kickstart", self.kickstart, low=0.0, strict=False)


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
    # Beyond the paper: behaviour cloning of a hand-written rule (an actor that learns nothing:
    # greedy_local, greedy) before the RL updates; None: RL from the start, as the paper.
    imitate: Optional[str] = None
    imitation: ImitationConfig = field(default_factory=ImitationConfig)

    def validate(self) -> None:
        check_int("train.episodes", self.episodes, low=0)
        self.imitation.validate()
        if self.imitate is not None:
            check_choice("train.imitate", self.imitate, imitation_teachers())
        elif self.imitation.kickstart > 0:
            raise ValueError(
                f"train.imitation.kickstart = {self.imitation.kickstart!r} is not allowed with train.imitate = null: "
                f"there is no rule to imitate; expected train.imitate=<one of {', '.join(imitation_teachers())}>"
            )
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


def imitation_teachers() -> tuple[str, ...]:
    """The rules ``train.imitate`` may name: the registered dispatch rules (fixed actors that act on
    purpose; uniformly random actions teach nothing)."""
    return dispatch_rules()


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
    # One schema per choice (uam_torchrl.components): filled by the algo preset's defaults list or
    # trainer=/actor=/critic=.
    trainer: Any = MISSING
    actor: Any = MISSING
    critic: Any = MISSING
    train: TrainConfig = field(default_factory=TrainConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    # Seeds trained together in one process (uam_torchrl.train): one run directory per seed under
    # this run's, seed_<k>/, each as `seed=<k>` alone would write it. None: the one run of `seed`.
    seeds: Optional[list[int]] = None
    device: str = "cpu"
    resume: Optional[str] = None  # a run directory to continue
    # The name reports give this run's setting (default: the algorithm's); a preset or sweep that
    # changes more than the algorithm (commnet_ctde_literal) sets it, so settings never mix in a table.
    label: Optional[str] = None
    threads: Optional[int] = None  # torch intra-op threads; set 1 when a launcher runs jobs side by side

    @property
    def components(self) -> Components:
        return Components(trainer=self.trainer, actor=self.actor, critic=self.critic)

    def _check_rules_see_every_pad(self) -> None:
        """A rule on an actor's information, as a prior or a teacher, reads which pad each queue and
        distance belongs to from an observation of every pad (or the egocentric frame, which places
        each pad it lists): refused here, before a run directory is written, not when the rule is built."""
        nearest = self.env.observation.nearest_vertiports
        if self.env.observation.frame == "egocentric":
            return
        uses = {"actor.prior": getattr(self.actor, "prior", None), "train.imitate": self.train.imitate}
        for field_name, rule in uses.items():
            if nearest is not None and rule in dispatch_rules(reads_global_state=False):
                raise ValueError(
                    f"{field_name} = {rule!r} is not allowed with env.observation.nearest_vertiports = {nearest!r}: "
                    "the rule reads which pad each queue and distance belongs to from an observation of every "
                    "pad; expected env.observation.nearest_vertiports=null, or env.observation.frame=egocentric"
                )

    def validate(self) -> None:
        self.env.validate()
        if not str(self.algo.name).strip():
            raise ValueError(f"algo.name = {self.algo.name!r} is not allowed; expected a non-empty name")
        check_components(self.trainer, self.actor, self.critic)
        self.train.validate()
        if self.train.imitate is not None and not (self.trainer.trainable and self.trainer.needs_critic):
            raise ValueError(
                f"train.imitate = {self.train.imitate!r} is not allowed with trainer = {self.trainer.name!r}: "
                "imitation trains a policy's logits and its critic; expected an actor-critic trainer (td_ac, ppo)"
            )
        self._check_rules_see_every_pad()
        self.eval.validate()
        self.logger.validate()
        if self.threads is not None:
            check_int("threads", self.threads, low=1)
        if self.seeds is not None:
            check_seeds(self.seeds)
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


def check_seeds(seeds) -> None:
    """``seeds=[...]``: at least one, each an integer >= 0, none twice."""
    if not len(seeds):
        raise ValueError("seeds = [] is not allowed; expected a list of one or more seeds, e.g. seeds=[0,1,2]")
    for k, seed in enumerate(seeds):
        check_int(f"seeds[{k}]", seed, low=0)
    repeated = sorted({seed for seed in seeds if list(seeds).count(seed) > 1})
    if repeated:
        raise ValueError(
            f"seeds = {list(seeds)} is not allowed: seed {repeated[0]} is repeated; each seed is its own "
            "run, give it once"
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


def seeds_name(seed, seeds) -> str:
    """How run directories name the seeds: seed3 (one run), seeds0-9 (a range trained together),
    seeds2_0_7 (any other list)."""
    if not seeds:
        return f"seed{seed}"
    seeds = list(seeds)
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds{seeds[0]}-{seeds[-1]}"
    return "seeds" + "_".join(str(s) for s in seeds)


def register_configs() -> None:
    """The whole run's schema (conf/config.yaml starts from it), each group's, and every component
    as a group choice (trainer=ppo, actor=hybrid, critic=independent): the dataclasses are the
    defaults, conf/ holds only what a preset changes; and the ``seeds_name`` resolver directories use."""
    OmegaConf.register_new_resolver("seeds_name", seeds_name, replace=True)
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
    for group, registered in REGISTRY.items():
        for name, entry in registered.items():
            # trainer=none takes any learner's key (ignored; see NoTrainerConfig), so untyped here.
            cs.store(group=group, name=name, node={"name": name} if entry.schema is NoTrainerConfig else entry.schema)


def _component(group: str, node) -> Any:
    """``node`` (a mapping with ``name``) as its choice's typed, unvalidated config."""
    values = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node
    if not isinstance(values, dict):
        raise ValueError(f"{group} is missing: pick one with {group}=<choice> (one of {choices(group)})")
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
    """Typed, validated RunConfig from a Hydra/OmegaConf config or a saved one. Its refusals name
    env keys as the command line does (``env.reserve.soc``)."""
    container = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    parts = {group: container.get(group) for group in GROUPS}
    container.update(dict.fromkeys(GROUPS))  # typed per choice below, not by RunConfig's Any
    schema = OmegaConf.structured(RunConfig)
    with keys_as_typed("env"):
        run = OmegaConf.to_object(OmegaConf.merge(schema, container))
        for group, node in parts.items():
            setattr(run, group, _component(group, node))
        run.validate()
    return run
