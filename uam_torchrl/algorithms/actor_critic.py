"""TD actor-critic (paper Sec. IV-C): the critic minimises δ², each actor ascends δ · ∇ log π(a_j | o_j),
with δ = r + γ V(s') − V(s). Built on TorchRL's A2CLoss with a one-step TD(0) value estimator, which
is exactly that objective; actors and critic differ between the algorithms that use it."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives import A2CLoss, ValueEstimators

from uam_torchrl.algorithms.base import Algorithm, as_team_reward, replay_buffer, with_agent_done
from uam_torchrl.config import AlgoConfig
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.models import CentralizedCritic, CommNet, HybridActorNet, independent_critics, masked_policy
from uam_torchrl.models import mlp_actor_net

VALUE_KEY = (GROUP, "state_value")


def actor_network(config: AlgoConfig, env: UAMEnv) -> torch.nn.Module:
    common = dict(n_agents=env.num_agents, n_agent_inputs=env.obs_layout.size, n_agent_outputs=env.action_spec[
        env.action_key].space.n, hidden=config.hidden, comm_steps=config.comm_steps, device=env.device)
    if config.actor == "commnet":
        return CommNet(comm_range_m=config.comm_range_m, **common)
    if config.actor == "hybrid":
        return HybridActorNet(**common)
    if config.actor == "mlp":
        return mlp_actor_net(obs_dim=common["n_agent_inputs"], n_actions=common["n_agent_outputs"],
                             n_agents=env.num_agents, hidden=config.hidden, comm_steps=config.comm_steps,
                             device=env.device)
    raise ValueError(f"algo.actor = {config.actor!r} has no network; expected 'commnet', 'hybrid' or 'mlp'")


def critic_module(config: AlgoConfig, env: UAMEnv) -> TensorDictModule:
    if config.critic == "centralized":
        net = CentralizedCritic(state_dim=env.state_layout.size, n_agents=env.num_agents,
                                hidden=config.critic_hidden, device=env.device)
        return TensorDictModule(net, in_keys=["state"], out_keys=[VALUE_KEY])
    if config.critic == "independent":
        net = independent_critics(obs_dim=env.obs_layout.size, n_agents=env.num_agents,
                                  hidden=config.critic_hidden, device=env.device)
        return TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[VALUE_KEY])
    raise ValueError(f"algo.critic = {config.critic!r} has no network; expected 'centralized' or 'independent'")


class ActorCritic(Algorithm):
    """Masked actors and a critic with their own Adam optimizers; subclasses supply ``self.loss``."""

    def __init__(self, config: AlgoConfig, env: UAMEnv):
        super().__init__(config, env)
        self._policy = masked_policy(actor_network(config, env), env.action_key,
                                     uses_position=config.comm_range_m is not None)
        self.critic = critic_module(config, env)
        self.actor_optimizer = torch.optim.Adam(self._policy.parameters(), lr=config.lr_actor)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic)
        self.replay = None

    def set_loss_keys(self, loss, env: UAMEnv) -> None:
        loss.set_keys(action=env.action_key, reward=env.reward_key, sample_log_prob=(GROUP, "action_log_prob"),
                      value=VALUE_KEY, advantage=(GROUP, "advantage"), value_target=(GROUP, "value_target"),
                      done=(GROUP, "done"), terminated=(GROUP, "terminated"))

    def prepare(self, batch: TensorDictBase) -> TensorDictBase:
        batch = with_agent_done(batch, self.reward_key)
        return as_team_reward(batch, self.reward_key) if self.config.reward == "team" else batch

    def optimize(self, losses: TensorDictBase) -> dict[str, float]:
        """One gradient step on actor and critic; returns the losses and gradient norms."""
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
        }
        self.actor_optimizer.step()
        self.critic_optimizer.step()
        for name in ("entropy", "clip_fraction"):
            if name in losses.keys():
                logs[name] = losses[name].item()
        return logs

    def state_dict(self) -> dict:
        state = {
            "actor": self._policy.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
        }
        if self.replay is not None and len(self.replay) <= 5_000:  # a small buffer is cheap to keep
            state["replay"] = self.replay.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self._policy.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        if self.replay is not None and "replay" in state:
            self.replay.load_state_dict(state["replay"])


class TDActorCritic(ActorCritic):
    def __init__(self, config: AlgoConfig, env: UAMEnv):
        super().__init__(config, env)
        self.loss = A2CLoss(actor_network=self._policy, critic_network=self.critic,
                            entropy_bonus=config.entropy_coeff > 0, entropy_coeff=config.entropy_coeff,
                            critic_coeff=config.critic_coeff, loss_critic_type="l2")
        self.set_loss_keys(self.loss, env)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=config.gamma)
        if config.replay:
            self.replay = replay_buffer(config, env)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        transitions = self.prepare(batch).reshape(-1)
        if self.replay is not None:
            self.replay.extend(transitions)
        logs: dict[str, float] = {}
        for _ in range(self.config.updates_per_batch):
            if self.replay is not None:
                logs = self._step(self.replay.sample())
                continue
            # On-policy: the fresh batch, in `minibatches` random parts (1: one step on all of it).
            order = torch.randperm(transitions.numel(), device=transitions.device)
            for index in order.chunk(self.config.minibatches):
                logs = self._step(transitions[index])
        if "entropy" not in logs:  # no entropy bonus: measure the policy's entropy once, for the log
            with torch.no_grad():
                logs["entropy"] = self._policy.get_dist(transitions).entropy().mean().item()
        return logs

    def _step(self, sample: TensorDictBase) -> dict[str, float]:
        with torch.no_grad():  # δ and its target, without gradients through V(s'); the loss reuses them
            self.loss.value_estimator(sample)
        td_error = sample.get((GROUP, "advantage"))
        logs = self.optimize(self.loss(sample))
        logs.update(td_error_mean=td_error.mean().item(), td_error_abs=td_error.abs().mean().item())
        return logs
