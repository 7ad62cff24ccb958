"""PPO with GAE for any actor and critic (beyond the paper; commnet_mappo and its kin), on TorchRL's
ClipPPOLoss and GAE estimator."""

from __future__ import annotations

import warnings

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from uam_torchrl.algorithms.actor_critic import ActorCritic
from uam_torchrl.algorithms.base import (
    TEACHER_ACTION_KEY,
    TEACHER_VALID_KEY,
    mean_logs,
    minibatches,
    teacher_cross_entropy,
)
from uam_torchrl.env import UAMEnv

ADVANTAGE_OVER_AGENTS_WARNING = "You requested advantage normalization and the advantage key has more dimensions"


class KickstartedClipPPOLoss(ClipPPOLoss):
    """TorchRL's ClipPPOLoss plus, with ``kickstart`` set (imitation.Kickstart), its weight × the
    cross-entropy of the rule's actions, under the distribution the surrogate computed already (no
    second forward of the actor). Without it, ClipPPOLoss's outputs unchanged."""

    kickstart = None

    def _log_weight(self, tensordict, adv_shape):
        out = super()._log_weight(tensordict, adv_shape)
        self._current_dist = out[1]
        return out

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = super().forward(tensordict)
        dist, self._current_dist = self._current_dist, None
        if self.kickstart is not None:
            teacher_log_prob = dist.log_prob(tensordict.get(TEACHER_ACTION_KEY))
            teacher_ce = teacher_cross_entropy(teacher_log_prob, tensordict.get(TEACHER_VALID_KEY))
            out.set("teacher_ce", teacher_ce.detach())
            out.set("loss_imitation", self.kickstart.weight * teacher_ce)
        return out


class PPOActorCritic(ActorCritic):
    def __init__(self, components, env: UAMEnv):
        super().__init__(components, env)
        config = self.config
        self.loss = KickstartedClipPPOLoss(
            actor_network=self._policy,
            critic_network=self.critic,
            clip_epsilon=config.clip_epsilon,
            entropy_bonus=config.entropy_coeff > 0,
            entropy_coeff=config.entropy_coeff,
            critic_coeff=config.critic_coeff,
            normalize_advantage=True,
            loss_critic_type="l2",
            log_explained_variance=True,  # with clip_fraction and kl_approx: logged (actor_critic.DIAGNOSTICS)
        )
        self.set_loss_keys(self.loss, env)
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=config.gamma, lmbda=config.gae_lambda)

    def set_kickstart(self, kickstart) -> None:
        super().set_kickstart(kickstart)
        self.loss.kickstart = kickstart

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        batch = self.prepare(batch)
        with torch.no_grad():  # GAE over each environment's episode (time is the last batch dim)
            self.loss.value_estimator(
                batch, params=self.loss.critic_network_params, target_params=self.loss.target_critic_network_params
            )
        transitions = batch.reshape(-1)
        steps_logs = []
        with warnings.catch_warnings():
            # The advantage is standardised over the mini-batch and its agents together, on purpose
            # (one scale for the team, as MAPPO): TorchRL warns that agents could be kept apart.
            warnings.filterwarnings("ignore", message=ADVANTAGE_OVER_AGENTS_WARNING)
            for _ in range(self.config.ppo_epochs):
                for sample in minibatches(transitions, self.config.minibatches):
                    steps_logs.append(self.optimize(self.loss(sample)))
        return mean_logs(steps_logs)
