"""Imitation before reinforcement (beyond the paper; ``train.imitate=<rule>``): behaviour cloning of a
hand-written rule, on the rule's own states and on the learner's (DAgger, Ross et al. 2011), so that
RL starts from a policy that already serves passengers (as kickstarting does, Schmitt et al. 2018).

Round 0 plays ``train.num_envs`` episodes with the rule acting; each later round plays them with
the learner acting (sampled, as in training). Every state visited is labelled with the rule's
action there, and the rounds' states are pooled. After each round the actor takes
``train.imitation.updates`` Adam steps on the cross-entropy of the rule's actions under its masked
policy,

    L_actor = − mean over transitions and agents of log π(a_rule | o_j), π = softmax over valid actions,

(the rare states where the rule's action is masked, so that the env carries out another, left out)

and, with ``train.imitation.critic``, the critic steps on the squared error to each episode's
discounted return from that state (the trainer's γ, and its team or individual reward), so that
RL's first advantages come from a critic that has seen the imitated policy.

With ``train.imitation.kickstart`` = λ₀ > 0 the rule keeps teaching during RL (kickstarting,
Schmitt et al. 2018): every RL batch's states are labelled with the rule's action there, and the
trainer's loss adds λ_i times their cross-entropy (the same L_actor, on the states the RL policy
visits), λ_i = λ₀ · max(0, 1 − (i − 1) / ``kickstart_iterations``) in RL iteration i. The weight
reaches 0, so RL alone has the last word and can leave the teacher behind.

The phase plays its own env (seeded ``seed + IMITATION_SEED_OFFSET``) and uses the run's torch
stream, so a run without it is unchanged bit for bit, and a seed trained among others imitates
exactly as alone. It writes ``imitation_log.csv`` (per round: the acting policy's services, the
loss, the agreement with the rule) and the imitated policy's evaluation in ``imitation/`` (the
same files as the run's final evaluation): the services after imitation alone, beside those after
RL in the run's metrics.json.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uam_torchrl.algorithms.base import TEACHER_ACTION_KEY, TEACHER_VALID_KEY, labelled_cross_entropy
from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.algorithms.networks import VALUE_KEY
from uam_torchrl.config import RunConfig
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.models import masked_log_softmax
from uam_torchrl.models.actors import LOGITS_KEY, MASK_KEY
from uam_torchrl.rundir import IMITATION_DIR, IMITATION_LOG, write_rows_atomic

IMITATION_SEED_OFFSET = 1_000_003  # apart from every training and evaluation seed a sweep uses
LOG_FIELDS = ("round", "acting", "services", "loss_actor", "loss_critic", "agreement", "transitions")


class Kickstart:
    """The rule as a teacher during RL: ``label`` writes its actions into a batch, ``at`` sets the
    weight of the iteration, which the trainers' losses multiply the cross-entropy by."""

    def __init__(self, rule: str, env: UAMEnv, weight: float, iterations: int):
        self.teacher = fixed_policy(rule, env)
        self.initial_weight, self.iterations = weight, iterations
        self.weight = weight

    @classmethod
    def of(cls, run: RunConfig, env: UAMEnv) -> "Kickstart | None":
        config = run.train.imitation
        if config.kickstart == 0:
            return None
        return cls(run.train.imitate, env, config.kickstart, config.kickstart_iterations)

    def at(self, iteration: int) -> float:
        """Set (and return) the weight of RL iteration ``iteration`` (1 the first)."""
        self.weight = self.initial_weight * max(0.0, 1.0 - (iteration - 1) / self.iterations)
        return self.weight

    def label(self, batch: TensorDict) -> TensorDict:
        return label_with_rule(self.teacher, batch)


@torch.no_grad()
def label_with_rule(teacher, batch: TensorDict) -> TensorDict:
    """``batch`` with the rule's action in each state (TEACHER_ACTION_KEY) and whether the mask allows
    it (TEACHER_VALID_KEY: where it does not, the env carries out another, and that teaches nothing)."""
    action = teacher(batch.select(*teacher.in_keys).clone())[teacher.out_keys[0]]
    batch.set(TEACHER_ACTION_KEY, action)
    batch.set(TEACHER_VALID_KEY, batch[MASK_KEY].gather(-1, action[..., None])[..., 0])
    return batch


def discounted_returns(reward: torch.Tensor, gamma: float) -> torch.Tensor:
    """(B, T, J, 1) rewards of whole episodes -> the return from each step to the episode's end."""
    returns = torch.zeros_like(reward)
    running = torch.zeros_like(reward[:, 0])
    for t in range(reward.shape[1] - 1, -1, -1):
        running = reward[:, t] + gamma * running
        returns[:, t] = running
    return returns


def _labelled(rollout: TensorDict, teacher, keys: list, run: RunConfig) -> TensorDict:
    """The rollout's states (flattened over environments and steps) with the rule's action there
    and, for the critic, the return from there."""
    states = label_with_rule(teacher, rollout.select(*keys).clone())
    reward = rollout["next", GROUP, "reward"]
    if run.trainer.reward == "team":
        reward = reward.mean(-2, keepdim=True).expand_as(reward)
    states.set((GROUP, "return"), discounted_returns(reward, run.trainer.gamma))
    return states.reshape(-1)


def _services(rollout: TensorDict) -> float:
    return rollout["next", GROUP, "info", "services"][:, -1].sum(-1).mean().item()


def imitate(algo, run: RunConfig, run_dir: Path, device: str = "cpu") -> list[dict]:
    """Clone ``run.train.imitate``'s actions into ``algo``'s actor (and fit its critic); writes the
    log and the imitated policy's evaluation into ``run_dir``. Returns the log's rows."""
    from uam_torchrl.evaluate import evaluate_to

    config = run.train.imitation
    env = UAMEnv(run.env, num_envs=run.train.num_envs, device=device, seed=run.seed + IMITATION_SEED_OFFSET)
    teacher = fixed_policy(run.train.imitate, env)
    logits_module = algo.policy.module[0]
    critic = algo.critic
    keys = sorted({*logits_module.in_keys, *teacher.in_keys, *critic.in_keys, MASK_KEY}, key=str)
    actor_optimizer = torch.optim.Adam(logits_module.parameters(), lr=config.lr)
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=run.trainer.lr_critic)
    pool: list[TensorDict] = []
    rows = []
    for round_index in range(config.rounds):
        acting = teacher if round_index == 0 else algo.policy
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            rollout = env.rollout(env.num_steps, policy=acting, break_when_any_done=False)
        pool.append(_labelled(rollout, teacher, keys, run))
        data = torch.cat(pool)
        logs = [
            _step(data, logits_module, critic, actor_optimizer, critic_optimizer, config) for _ in range(config.updates)
        ]
        row = {
            "round": round_index,
            "acting": run.train.imitate if round_index == 0 else "learner",
            "services": _services(rollout),
            "loss_actor": sum(log[0] for log in logs[-10:]) / len(logs[-10:]),
            "loss_critic": sum(log[1] for log in logs[-10:]) / len(logs[-10:]) if config.critic else None,
            "agreement": _agreement(data, logits_module),
            "transitions": data.numel(),
        }
        rows.append(row)
        print(
            f"imitation round {round_index}: {row['acting']} served {row['services']:.1f}, "
            f"loss {row['loss_actor']:.3f}, agreement with {run.train.imitate} {row['agreement']:.3f}"
        )
    write_rows_atomic(run_dir / IMITATION_LOG, list(LOG_FIELDS), [[row[f] for f in LOG_FIELDS] for row in rows])
    evaluate_to(run_dir / IMITATION_DIR, algo.policy, run, extra={"imitated": run.train.imitate})
    return rows


def _masked_log_probs(logits_module, batch: TensorDict) -> torch.Tensor:
    logits = logits_module(batch.select(*logits_module.in_keys).clone())[LOGITS_KEY]
    return masked_log_softmax(logits, batch[MASK_KEY])


def _step(data, logits_module, critic, actor_optimizer, critic_optimizer, config) -> tuple[float, float]:
    index = torch.randint(data.numel(), (min(config.batch_size, data.numel()),), device=data.device)
    batch = data[index]
    log_probs = _masked_log_probs(logits_module, batch)
    loss_actor = labelled_cross_entropy(log_probs, batch)
    actor_optimizer.zero_grad(set_to_none=True)
    loss_actor.backward()
    actor_optimizer.step()
    loss_critic = torch.zeros(())
    if config.critic:
        value = critic(batch.select(*critic.in_keys).clone())[VALUE_KEY]
        loss_critic = (value - batch[GROUP, "return"]).pow(2).mean()
        critic_optimizer.zero_grad(set_to_none=True)
        loss_critic.backward()
        critic_optimizer.step()
    return loss_actor.item(), loss_critic.item()


@torch.no_grad()
def _agreement(data: TensorDict, logits_module) -> float:
    """Share of (transition, agent) pairs where the actor's most likely valid action is the rule's
    (among those where the rule's action is valid)."""
    agree, valid = [], []
    for part in data.split(4096):
        agree.append((_masked_log_probs(logits_module, part).argmax(-1) == part[TEACHER_ACTION_KEY]).reshape(-1))
        valid.append(part[TEACHER_VALID_KEY].reshape(-1))
    agree, valid = torch.cat(agree), torch.cat(valid)
    return (agree & valid).sum().item() / max(1, valid.sum().item())
