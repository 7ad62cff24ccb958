"""The simulator as a PettingZoo ``ParallelEnv``, for MARL code outside TorchRL (EPyMARL, RLlib,
CleanRL-style scripts, SuperSuit pipelines):

    from uam_torchrl.pettingzoo import parallel_env
    env = parallel_env()                      # EnvConfig() defaults, as UAMEnv
    observations, infos = env.reset(seed=0)
    mask = observations["uam_0"]["action_mask"]

One ``UAMEnv`` with one environment underneath; every rule (masking, energy, passengers, reward)
is the simulator's. Spaces (docs/environment.md, "Use from PettingZoo"):

- ``observation_space(agent)``: ``Dict(observation=Box(obs_layout.size), action_mask=Box{0,1}^11 int8)``,
  the Box bounded by ``UAMEnv.observation_bounds()``; ``action_space(agent)``: ``Discrete(11)``;
  ``state_space``: ``Box(state_layout.size)``, the centralized critic's input.
- The episode ends after the paper's fixed horizon T as a **truncation** (``terminations`` stay
  False): nothing in the task ends early, the horizon is a time limit. The observation carries the
  time left, so a learner may still treat T as terminal, as ``UAMEnv``'s ``terminated`` flag does
  for TorchRL's value estimators.
- An action outside the mask is carried out as HOLD, as in ``UAMEnv``.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from tensordict import TensorDict

from uam_torchrl.env import AGENT_COUNTERS, GROUP, NUM_ACTIONS, EnvConfig, UAMEnv
from uam_torchrl.env.config import env_config_from_mapping, keys_as_typed

RENDER_MODES = ("rgb_array", "human")
AGENT_PREFIX = "uam_"


def parallel_env(config: EnvConfig | dict | None = None, render_mode: str | None = None) -> UAMParallelEnv:
    """A PettingZoo ParallelEnv over one simulator instance (``config``: an ``EnvConfig``, a dict of
    its settings as the ``env`` group takes them, e.g. ``{"reserve": {"minutes": 20}}``, or None for
    the defaults). A refused setting is named under ``config`` (``config.reserve.soc = 1.5 ...``)."""
    return UAMParallelEnv(config, render_mode=render_mode)


class UAMParallelEnv(ParallelEnv):
    metadata = {"name": "uam_v0", "render_modes": list(RENDER_MODES), "render_fps": 4, "is_parallelizable": True}

    def __init__(self, config: EnvConfig | dict | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode = {render_mode!r} is not allowed; expected None or one of {RENDER_MODES}")
        if config is not None and not isinstance(config, (EnvConfig, dict)):
            raise ValueError(
                f"config = {config!r} is not allowed; expected an EnvConfig, a dict of its settings, or None"
            )
        self.render_mode = render_mode
        with keys_as_typed("config"):
            if isinstance(config, dict):
                config = env_config_from_mapping(config)
            self._env = UAMEnv(config, num_envs=1)
        self.config = self._env.config
        self.possible_agents = [f"{AGENT_PREFIX}{j}" for j in range(self._env.num_agents)]
        self.agents: list[str] = []
        low, high = (bound.cpu().numpy() for bound in self._env.observation_bounds())
        # One space object per agent, returned by every call (PettingZoo's convention).
        self.observation_spaces = {
            agent: spaces.Dict(
                {
                    "observation": spaces.Box(low, high, dtype=np.float32),
                    "action_mask": spaces.Box(0, 1, (NUM_ACTIONS,), dtype=np.int8),
                }
            )
            for agent in self.possible_agents
        }
        self.action_spaces = {agent: spaces.Discrete(NUM_ACTIONS) for agent in self.possible_agents}
        state_low, state_high = (bound.cpu().numpy() for bound in self._env.state_bounds())
        self.state_space = spaces.Box(state_low, state_high, dtype=np.float32)
        self._last: TensorDict | None = None
        self._previous: TensorDict | None = None  # the step before, for what changed (rendering)
        self._renderer = None
        self._window = None

    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    @property
    def simulator(self) -> UAMEnv:
        """The TorchRL ``UAMEnv`` underneath (one environment)."""
        return self._env

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._env.set_seed(int(seed))
        out = self._env.reset()
        self.agents = self.possible_agents[:]
        self._previous, self._last = None, out
        if self.render_mode == "human":
            self.render()
        return self._observations(out), self._infos(out)

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode (every agent is truncated); call reset() first")
        unknown = sorted(set(actions) - set(self.possible_agents))
        missing = [agent for agent in self.agents if agent not in actions]
        if unknown or missing:
            raise KeyError(
                f"actions must name every live agent {self.agents[0]} … {self.agents[-1]} exactly once; "
                f"missing {missing}, unknown {unknown}"
            )
        index = [self._action_index(agent, actions[agent]) for agent in self.possible_agents]
        step_in = self._last.clone(False)
        step_in.set((GROUP, "action"), torch.tensor([index], dtype=torch.long, device=self._env.device))
        out = self._env.step(step_in)["next"]
        self._previous, self._last = self._last, out
        reward = out[GROUP, "reward"][0, :, 0].tolist()
        over = bool(out["done"].item())
        rewards = dict(zip(self.possible_agents, reward))
        terminations = dict.fromkeys(self.possible_agents, False)
        truncations = dict.fromkeys(self.possible_agents, over)
        observations, infos = self._observations(out), self._infos(out)
        if over:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        if self._last is None:
            raise RuntimeError("state() called before reset()")
        return self._last["state"][0].cpu().numpy().astype(np.float32)

    def render(self):
        if self.render_mode is None:
            return None
        if self._last is None:
            raise RuntimeError("render() called before reset()")
        from uam_torchrl.render import FrameRenderer, snapshot

        snap = snapshot(self._env, self._last, self._previous)
        if self._renderer is not None and self._renderer.vertiport_map is not snap.vertiport_map:
            self._renderer.close()  # per-environment maps: a reset drew another city
            self._renderer = None
        if self._renderer is None:
            self._renderer = FrameRenderer(self._env, vertiport_map=snap.vertiport_map)
        frame = self._renderer.frame(snap)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None

    # ------------------------------------------------------------------ helpers
    def _action_index(self, agent: str, action) -> int:
        value = np.asarray(action)
        if value.shape != () or not np.issubdtype(value.dtype, np.integer) or not 0 <= int(value) < NUM_ACTIONS:
            raise ValueError(
                f"action of {agent} = {action!r} is not allowed; expected an integer in "
                f"0..{NUM_ACTIONS - 1} (Discrete({NUM_ACTIONS}))"
            )
        return int(value)

    def _observations(self, out: TensorDict) -> dict:
        observation = out[GROUP, "observation"][0].cpu().numpy().astype(np.float32)
        mask = out[GROUP, "action_mask"][0].cpu().numpy().astype(np.int8)
        return {
            agent: {"observation": observation[j], "action_mask": mask[j]}
            for j, agent in enumerate(self.possible_agents)
        }

    def _infos(self, out: TensorDict) -> dict:
        info = out[GROUP, "info"][0]
        counters = {name: info[name].cpu().numpy() for name in AGENT_COUNTERS}
        position_m = info["position_m"].cpu().numpy()
        return {
            agent: {**{name: float(value[j]) for name, value in counters.items()}, "position_m": position_m[j]}
            for j, agent in enumerate(self.possible_agents)
        }

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            figure, axes = plt.subplots()
            axes.axis("off")
            self._window = (figure, axes.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])
