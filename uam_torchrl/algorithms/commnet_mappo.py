"""CommNet actors and the centralized critic trained with PPO and GAE (beyond the paper), on
TorchRL's ClipPPOLoss and GAE estimator."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from uam_torchrl.algorithms.actor_critic import VALUE_KEY, actor_network, critic_module
from uam_torchrl.algorithms.base import Algorithm, as_team_reward, with_agent_done
from uam_torchrl.config import AlgoConfig
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.models import masked_policy

DEFAULTS = {"actor": "commnet", "critic": "centralized", "reward": "team"}


class CommNetMAPPO(Algorithm):
    def __init__(self, config: AlgoConfig, env: UAMEnv):
        super().__init__(config, env)
        self._policy = masked_policy(actor_network(config, env), env.action_key,
                                     uses_position=config.comm_range_m is not None)
        self.critic = critic_module(config, env)
        self.loss = ClipPPOLoss(actor_network=self._policy, critic_network=self.critic,
                                clip_epsilon=config.clip_epsilon, entropy_bonus=config.entropy_coeff > 0,
                                entropy_coeff=config.entropy_coeff, critic_coeff=config.critic_coeff,
                                normalize_advantage=True, loss_critic_type="l2")
        self.loss.set_keys(action=env.action_key, reward=env.reward_key, sample_log_prob=(GROUP, "action_log_prob"),
                           value=VALUE_KEY, advantage=(GROUP, "advantage"), value_target=(GROUP, "value_target"),
                           done=(GROUP, "done"), terminated=(GROUP, "terminated"))
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=config.gamma, lmbda=config.gae_lambda)
        self.actor_optimizer = torch.optim.Adam(self._policy.parameters(), lr=config.lr_actor)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic)

    @property
    def policy(self):
        return self._policy

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        batch = with_agent_done(batch, self.reward_key)
        if self.config.reward == "team":
            batch = as_team_reward(batch, self.reward_key)
        with torch.no_grad():  # GAE over each environment's episode (time is the last batch dim)
            self.loss.value_estimator(batch, params=self.loss.critic_network_params,
                                      target_params=self.loss.target_critic_network_params)
        transitions = batch.reshape(-1)
        size = transitions.numel() // self.config.minibatches
        sums: dict[str, float] = {}
        steps = 0
        for _ in range(self.config.ppo_epochs):
            for index in torch.randperm(transitions.numel(), device=transitions.device).split(size):
                losses = self.loss(transitions[index])
                total = losses["loss_objective"] + losses["loss_critic"] + losses.get("loss_entropy", 0.0)
                self.actor_optimizer.zero_grad(set_to_none=True)
                self.critic_optimizer.zero_grad(set_to_none=True)
                total.backward()
                logs = {
                    "loss_actor": losses["loss_objective"].item(),
                    "loss_critic": losses["loss_critic"].item(),
                    "grad_norm_actor": torch.nn.utils.clip_grad_norm_(self._policy.parameters(),
                                                                      self.config.max_grad_norm).item(),
                    "grad_norm_critic": torch.nn.utils.clip_grad_norm_(self.critic.parameters(),
                                                                       self.config.max_grad_norm).item(),
                    "clip_fraction": losses["clip_fraction"].item() if "clip_fraction" in losses.keys() else 0.0,
                }
                if "entropy" in losses.keys():
                    logs["entropy"] = losses["entropy"].item()
                self.actor_optimizer.step()
                self.critic_optimizer.step()
                for name, value in logs.items():
                    sums[name] = sums.get(name, 0.0) + value
                steps += 1
        return {name: value / steps for name, value in sums.items()}

    def state_dict(self) -> dict:
        return {"actor": self._policy.state_dict(), "critic": self.critic.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self._policy.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])


build = CommNetMAPPO
