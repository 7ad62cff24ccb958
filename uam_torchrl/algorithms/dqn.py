"""Independent DQN baseline (paper Sec. V-B): per-agent Q-networks on local observations, ε-greedy
exploration over valid actions, replay (5·10⁴) with mini-batches of 32 and a target network, on
TorchRL's DQNLoss, QValueModule, EGreedyModule and TensorDictReplayBuffer."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, SoftUpdate, ValueEstimators

from uam_torchrl.algorithms.base import Algorithm, mean_logs, replay_buffer, spec_sizes, with_agent_done
from uam_torchrl.components import build
from uam_torchrl.env import GROUP, UAMEnv

ACTION_VALUE = (GROUP, "action_value")
MASK = (GROUP, "action_mask")


class IndependentDQN(Algorithm):
    """Q-values from the actor group's network (the dqn preset: MLP, one per agent)."""

    def __init__(self, components, env: UAMEnv):
        super().__init__(components, env)
        config = self.config
        action_spec = env.full_action_spec_unbatched[env.action_key]
        sizes = spec_sizes(env)
        net = build("actor", self.actor_config, env)
        in_keys = [
            (GROUP, "observation"),
            *([(GROUP, "info", "position_m")] if self.actor_config.uses_position else []),
        ]
        values = TensorDictModule(net, in_keys=in_keys, out_keys=[ACTION_VALUE])
        # Masked argmax: invalid actions are never the greedy choice.
        one_agent = Categorical(n=sizes.num_actions, device=env.device)
        greedy = QValueModule(
            action_value_key=ACTION_VALUE,
            action_mask_key=MASK,
            spec=one_agent,
            out_keys=[env.action_key, ACTION_VALUE, (GROUP, "chosen_action_value")],
        )
        self.qnet = TensorDictSequential(values, greedy)
        # ε falls linearly by epsilon_decay per update step (Table IV: 0.275 -> 0.01 by 5e-5).
        anneal_steps = max(1, round((config.epsilon_init - config.epsilon_end) / config.epsilon_decay))
        self.exploration = EGreedyModule(
            action_spec,
            eps_init=config.epsilon_init,
            eps_end=config.epsilon_end,
            annealing_num_steps=anneal_steps,
            action_key=env.action_key,
            action_mask_key=MASK,
            device=env.device,
        )
        self._policy = TensorDictSequential(self.qnet, self.exploration)
        self.loss = DQNLoss(self.qnet, delay_value=True, loss_function="l2", action_space=one_agent)
        self.loss.set_keys(
            action_value=ACTION_VALUE,
            action=env.action_key,
            value=(GROUP, "chosen_action_value"),
            reward=env.reward_key,
            done=(GROUP, "done"),
            terminated=(GROUP, "terminated"),
        )
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=config.gamma)
        self.target_update = SoftUpdate(self.loss, tau=config.target_tau)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.lr_actor)
        self.replay = replay_buffer(config, env)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        self.replay.extend(with_agent_done(batch, self.reward_key).reshape(-1))
        steps_logs = []
        for _ in range(self.config.updates_per_batch):
            losses = self.loss(self.replay.sample())
            self.optimizer.zero_grad(set_to_none=True)
            losses["loss"].backward()
            norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.max_grad_norm)
            self.optimizer.step()
            self.updates += 1
            self.target_update.step()
            self.exploration.step()
            steps_logs.append({"loss_q": losses["loss"].detach(), "grad_norm_q": norm})
        return {**mean_logs(steps_logs), "epsilon": self.exploration.eps.item()}

    def state_dict(self) -> dict:
        return {
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
