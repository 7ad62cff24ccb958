"""TD actor-critic (paper Sec. IV-C): the critic minimises δ², each actor ascends δ · ∇ log π(a_j | o_j),
with δ = r + γ V(s') − V(s). Built on TorchRL's A2CLoss with a one-step TD(0) value estimator, which
is exactly that objective; actors and critic differ between the algorithms that use it."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import A2CLoss, ValueEstimators

from uam_torchrl.algorithms.base import (
    DIAGNOSTICS,
    REPLAYED_STEPS,
    TEACHER_ACTION_KEY,
    TEACHER_VALID_KEY,
    Algorithm,
    as_team_reward,
    explained_variance,
    labelled_cross_entropy,
    mean_logs,
    minibatches,
    replay_buffer,
    spec_sizes,
    total_loss,
    with_agent_done,
)
from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.algorithms.networks import VALUE_KEY
from uam_torchrl.components import build
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.models import masked_entropy, masked_log_softmax, masked_policy
from uam_torchrl.models.prior import RulePriorNet


class ActorCritic(Algorithm):
    """Masked actors and a critic with their own Adam optimizers; subclasses supply ``update``."""

    def __init__(self, components, env: UAMEnv):
        super().__init__(components, env)
        config = self.config
        self.actor_net = build("actor", self.actor_config, env)
        if self.actor_config.prior is not None:  # the rule it starts from (models/prior.py)
            rule = fixed_policy(self.actor_config.prior, env).module
            self.actor_net = RulePriorNet(self.actor_net, rule, self.actor_config.prior_logit)
        self._policy = masked_policy(self.actor_net, env.action_key, uses_position=self.actor_config.uses_position)
        self.critic = build("critic", self.critic_config, env)
        # fused: one kernel per step over all parameters (Algorithm 1 takes 55 000 small steps).
        self.actor_optimizer = torch.optim.Adam(self._policy.parameters(), lr=config.lr_actor, fused=True)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic, fused=True)

    def set_kickstart(self, kickstart) -> None:
        """Label every RL batch with ``kickstart``'s rule and add its weighted cross-entropy to the
        actor's loss (train.imitation.kickstart)."""
        self.kickstart = kickstart

    def set_loss_keys(self, loss, env: UAMEnv) -> None:
        loss.set_keys(
            action=env.action_key,
            reward=env.reward_key,
            sample_log_prob=(GROUP, "action_log_prob"),
            value=VALUE_KEY,
            advantage=(GROUP, "advantage"),
            value_target=(GROUP, "value_target"),
            done=(GROUP, "done"),
            terminated=(GROUP, "terminated"),
        )

    def prepare(self, batch: TensorDictBase) -> TensorDictBase:
        batch = with_agent_done(batch, self.reward_key)
        if self.kickstart is not None:
            batch = self.kickstart.label(batch)
        return as_team_reward(batch, self.reward_key) if self.config.reward == "team" else batch

    def optimize(self, losses) -> dict[str, torch.Tensor]:
        """One gradient step on actor and critic; returns the losses and gradient norms as 0-d tensors
        (read once per batch by ``mean_logs``, not once per step: no host sync inside the loop)."""
        self.actor_optimizer.zero_grad(set_to_none=True)
        self.critic_optimizer.zero_grad(set_to_none=True)
        total_loss(losses).backward()
        logs = {
            "loss_actor": losses["loss_objective"].detach(),
            "loss_critic": losses["loss_critic"].detach(),
            "grad_norm_actor": torch.nn.utils.clip_grad_norm_(
                self._policy.parameters(), self.config.max_grad_norm, foreach=True
            ),
            "grad_norm_critic": torch.nn.utils.clip_grad_norm_(
                self.critic.parameters(), self.config.max_grad_norm, foreach=True
            ),
        }
        self.actor_optimizer.step()
        self.critic_optimizer.step()
        self.updates += 1
        for name, logged in DIAGNOSTICS.items():
            if name in losses.keys():
                logs[logged] = losses[name].detach().float().mean()  # ClipPPOLoss: one EV per agent
        return logs

    def state_dict(self) -> dict:
        state = {
            "actor": self._policy.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
        }
        return state

    def load_state_dict(self, state: dict) -> None:
        self._policy.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])

    def load_policy_state(self, state: dict) -> None:
        self._policy.load_state_dict(state["actor"])


class TDActorCritic(ActorCritic):
    """The TD actor-critic, one gradient step per mini-batch.

    Each step is exactly TorchRL's A2CLoss with a TD(0) value estimator (``reference_loss``; a test
    checks that both give the same losses and gradients), written as plain tensor code: Algorithm 1
    takes 55 000 steps of 32 transitions over the paper's budget, and at that size the tensordict
    machinery around each step costs several times the arithmetic.
    """

    def __init__(self, components, env: UAMEnv):
        super().__init__(components, env)
        config = self.config
        self.critic_in_key = self.critic.in_keys[0]
        self.actor_in_keys = self._policy.module[0].in_keys  # observation (and position for a ranged CommNet)
        self.mask_key = (GROUP, "action_mask")
        self.sample_keys = [
            self.critic_in_key,
            ("next", self.critic_in_key),
            ("next", GROUP, "terminated"),
            ("next", *self.reward_key),
            *self.actor_in_keys,
            self.mask_key,
            self.action_key,
        ]
        self.sample_keys = list(dict.fromkeys(self.sample_keys))  # a rule prior's actor reads the mask too
        self.target_key = (GROUP, "value_target")
        self.lambda_returns = None
        self.behaviour_log_prob_key = (GROUP, "action_log_prob")
        if config.importance_weight_clip is not None:
            self.sample_keys.append(self.behaviour_log_prob_key)
        if config.td_lambda > 0:
            self.lambda_returns = self.reference_loss(env, ValueEstimators.TDLambda, lmbda=config.td_lambda)
            self.sample_keys.append(self.target_key)
        self.num_agents = spec_sizes(env).num_agents
        if config.replay:
            self.replay = replay_buffer(config, env, fixed_batch=False)  # all of a batch's mini-batches at once

    def set_kickstart(self, kickstart) -> None:
        super().set_kickstart(kickstart)
        self.sample_keys += [TEACHER_ACTION_KEY, TEACHER_VALID_KEY]  # replayed with each transition

    def reference_loss(self, env: UAMEnv, estimator: ValueEstimators = ValueEstimators.TD0, **hyperparams) -> A2CLoss:
        loss = A2CLoss(
            actor_network=self._policy,
            critic_network=self.critic,
            entropy_bonus=self.config.entropy_coeff > 0,
            entropy_coeff=self.config.entropy_coeff,
            critic_coeff=self.config.critic_coeff,
            loss_critic_type="l2",
        )
        self.set_loss_keys(loss, env)
        loss.make_value_estimator(estimator, gamma=self.config.gamma, **hyperparams)
        return loss

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        if self.replay is not None:
            steps_logs = []
            for chunk in self.draw_index(batch).split(REPLAYED_STEPS):
                columns = self.replayed(chunk)
                for k in range(len(chunk)):
                    steps_logs.append(self._step({key: column[k] for key, column in columns.items()}))
            return mean_logs(steps_logs)
        batch = self.prepared(batch)
        steps_logs: list[dict[str, torch.Tensor]] = []
        for _ in range(self.config.updates_per_batch):
            # On-policy: the fresh batch, in `minibatches` random parts (1: one step on all of it).
            for sample in minibatches(batch.reshape(-1), self.config.minibatches):
                steps_logs.append(self._step(sample))
        return mean_logs(steps_logs)

    def prepared(self, batch: TensorDictBase) -> TensorDictBase:
        batch = self.prepare(batch)
        if self.lambda_returns is not None:
            with torch.no_grad():  # over each environment's episode (time is the last batch dim)
                self.lambda_returns.value_estimator(batch)
        return batch

    def draw_index(self, batch: TensorDictBase) -> torch.Tensor:
        """Replay: store ``batch``, then draw this batch's mini-batches: their transitions' places in
        the replay, (steps, |B|)."""
        transitions = self.prepared(batch).reshape(-1)
        self.replay.extend(transitions.select(*self.sample_keys))  # only what a step reads
        episodes = batch.shape[0]  # one finished episode per environment
        per_episode = self.config.updates_per_episode or self.num_agents  # None: J, one per agent
        steps = per_episode * episodes
        # All mini-batches drawn at once: the sampler draws indices uniformly with replacement,
        # so one draw of steps × |B| cut into steps parts is the same as steps draws of |B|.
        size = self.config.replay_batch_size
        index, _ = self.replay.sampler.sample(self.replay.storage, steps * size)
        return index.view(steps, size)

    def replayed(self, index: torch.Tensor) -> dict:
        """The columns a step reads of the replayed transitions at ``index`` (steps, |B|), each
        (steps, |B|, ...). The update reads them REPLAYED_STEPS steps at a time: all of an
        iteration's at once would be fresh memory of tens of MB per column and seed, which the
        allocator maps anew and the kernel zeroes on every iteration (docs/performance.md)."""
        rows = self.replay.storage.get(index.reshape(-1))
        return {key: rows.get(key).unflatten(0, index.shape) for key in self.sample_keys}

    def draws(self, batch: TensorDictBase) -> dict:
        """:meth:`draw_index` and :meth:`replayed` in one: all of this batch's mini-batch columns."""
        return self.replayed(self.draw_index(batch))

    @classmethod
    def together(cls, algos):
        """Replayed TD learners of several seeds step as one (algorithms/stacked_td.py), where their
        critic gains from it (``CriticConfig.stacks``) and their actor stacks (``stacked_td.stacks``);
        the others update seed by seed."""
        if len(algos) < 2 or algos[0].replay is None or not algos[0].critic_config.stacks:
            return None
        from uam_torchrl.algorithms.stacked_td import StackedTD, stacks

        return StackedTD(algos) if stacks(algos[0]) else None

    def losses(self, sample) -> dict[str, torch.Tensor]:
        """A2CLoss's outputs (TD(0) advantage, l2 critic loss, entropy bonus) for one mini-batch
        (a tensordict, or a dict of its ``sample_keys``)."""
        return self.loss_terms(sample, *self.network_outputs(sample))

    def network_outputs(self, sample, nets=None) -> tuple:
        """What a step's losses read of the networks: V(s) (n, J, 1), V(s') without gradient (None
        with TD(λ) targets, which the sample carries) and the actor's logits (n, J, actions).
        ``nets``: (actor, critic) to compute them with instead of this algorithm's own: the stacked
        seeds' networks (models/seeds.py) on (S, n, ...)."""
        actor_net, critic_net = nets if nets is not None else (self.actor_net, self.critic.module)
        value = critic_net(sample.get(self.critic_in_key))
        next_value = None
        if self.lambda_returns is None:
            with torch.no_grad():
                next_value = critic_net(sample.get(("next", self.critic_in_key)))
        logits = actor_net(*[sample.get(key) for key in self.actor_in_keys])
        return value, next_value, logits

    def loss_terms(self, sample, value, next_value, logits) -> dict[str, torch.Tensor]:
        """:meth:`losses` from the :meth:`network_outputs` (one seed's: the stacked seeds vmap it)."""
        with torch.no_grad():  # δ = r + γ V(s') − V(s), no gradient through the target
            if next_value is None:
                target = sample.get(self.target_key)
            else:
                not_terminated = ~sample.get(("next", GROUP, "terminated"))
                target = sample.get(("next", *self.reward_key)) + self.config.gamma * not_terminated * next_value
            advantage = target - value.detach()
            actor_advantage = advantage
            if self.config.normalize_advantage:
                actor_advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-6)
        log_p = masked_log_softmax(logits, sample.get(self.mask_key))
        action_log_p = log_p.gather(-1, sample.get(self.action_key)[..., None])  # (n, J, 1)
        if self.config.importance_weight_clip is not None:
            ratio = (action_log_p.detach() - sample.get(self.behaviour_log_prob_key).detach()[..., None]).exp()
            actor_advantage = actor_advantage * ratio.clamp_max(self.config.importance_weight_clip)
        out = {
            "loss_objective": -(action_log_p * actor_advantage).mean(),
            "loss_critic": self.config.critic_coeff * (value - target).pow(2).mean(),
            "advantage": advantage,
        }
        entropy = masked_entropy(log_p, sample.get(self.mask_key))
        out["entropy"] = entropy.detach().mean()
        out["explained_variance"] = explained_variance(target, value.detach())
        if self.config.entropy_coeff > 0:
            out["loss_entropy"] = -self.config.entropy_coeff * entropy.mean()
        if self.kickstart is not None:
            teacher_ce = labelled_cross_entropy(log_p, sample)
            out["teacher_ce"] = teacher_ce.detach()
            out["loss_imitation"] = self.kickstart.weight * teacher_ce
        return out

    def _step(self, sample) -> dict[str, torch.Tensor]:
        losses = self.losses(sample)
        td_error = losses.pop("advantage")
        logs = self.optimize(losses)
        logs.update(td_error_mean=td_error.mean(), td_error_abs=td_error.abs().mean())
        return logs
