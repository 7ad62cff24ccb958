"""The TD actor-critic of several seeds as one gradient step (``run.py seeds=[...]``).

Algorithm 1 takes 55 000 steps of 32 transitions per run, and at that size a step's cost is mostly
fixed cost per operator, not arithmetic. The seeds' actor and critic parameters are stacked along a
seed dimension and the networks run on all seeds' mini-batches at once (models/seeds.py: each
linear layer one batched product); ``torch.func.vmap`` runs the project's own
``TDActorCritic.loss_terms`` over their outputs, so each seed's losses reduce over its own
mini-batch. One fused Adam per network steps all seeds (Adam is elementwise, so each seed's moments
are its own), and each seed's gradient norm is clipped on its own. Each seed keeps its replay,
draws its mini-batches from its own stream, and its algorithm holds its parameters after every
update and its optimizer state at every checkpoint, in a single run's format.

Not bit-identical to a single run: the batched matrix products sum in another order (the
difference is of float rounding, 1e-7 relative per step; tests/test_seeds.py bounds one step to
1e-6), and trajectories that start equal drift apart once a sampled action differs.
"""

from __future__ import annotations

import copy
from typing import Sequence

import torch
from torch import nn
from torch.func import vmap
from torchrl.modules.models.multiagent import MultiAgentNetBase

from uam_torchrl.algorithms.base import DIAGNOSTICS, REPLAYED_STEPS, total_loss
from uam_torchrl.models.prior import RulePriorNet
from uam_torchrl.models.seeds import linear_weights, over_seeds


def _plain(net: nn.Module) -> nn.Module:
    """A network as modules that over_seeds can stack (models/seeds.py): a shared-parameter
    MultiAgentNetBase as its one inner network holding the same parameter objects (the nn.Linear
    modules are in there; it keeps them in TensorDictParams), taking its inputs as the
    MultiAgentNetBase does; a rule prior around its network made plain; other networks as they are."""
    if isinstance(net, RulePriorNet):
        return RulePriorNet(_plain(net.net), net.rule, net.logit, start_at_zero=False)
    if isinstance(net, MultiAgentNetBase) and net.share_params:
        core = copy.deepcopy(net._empty_net)
        net.params.to_module(core, return_swap=False)
        return _Concatenated(core)
    return net


def stacks(algo) -> bool:
    """Whether ``algo``'s networks can step as a stack: made plain, none is left a MultiAgentNetBase
    (an actor with one network per agent, ``actor.share_params=false``, keeps its parameters in
    TensorDictParams, which neither over_seeds nor functional_call can swap)."""
    return not any(isinstance(module, MultiAgentNetBase) for module in _Nets(algo).modules())


class _Concatenated(nn.Module):
    """``core`` on its inputs concatenated along the features, as MultiAgentNetBase calls it (a
    ranged CommNet reads the observation, then the position)."""

    def __init__(self, core: nn.Module):
        super().__init__()
        self.core = core

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.core(inputs[0] if len(inputs) == 1 else torch.cat(inputs, -1))


class _Nets(nn.Module):
    """One seed's actor and critic networks as one module: the stacked parameters' names and shapes."""

    def __init__(self, algo):
        super().__init__()
        self.actor = _plain(algo.actor_net)
        self.critic = algo.critic.module


class StackedTD:
    """``algos`` (TDActorCritic with replay, one per seed, the same config) updated as one."""

    def __init__(self, algos: Sequence):
        self.algos = list(algos)
        first = algos[0]
        self.config = first.config
        nets = [_Nets(algo) for algo in self.algos]
        named = [dict(net.named_parameters()) for net in nets]
        self.names = list(named[0])
        self.index = {name: k for k, name in enumerate(self.names)}
        # Each seed's own parameter objects (its policy and critic hold them), in self.names' order.
        self.sources = [[params[name] for name in self.names] for params in named]
        template = nets[0]
        self.transposed = linear_weights(template)  # kept as (S, in, out) (models/seeds.py)
        self.params = {
            name: self._layout(name, torch.stack([params[name].detach() for params in named])) for name in self.names
        }
        for tensor in self.params.values():
            tensor.requires_grad_(True)
        self.parts = {
            "actor": ([n for n in self.names if n.startswith("actor.")], [a.actor_optimizer for a in self.algos]),
            "critic": ([n for n in self.names if n.startswith("critic.")], [a.critic_optimizer for a in self.algos]),
        }
        lr = {"actor": self.config.lr_actor, "critic": self.config.lr_critic}
        self.optimizers = {
            part: torch.optim.Adam([self.params[n] for n in names], lr=lr[part], fused=True)
            for part, (names, _) in self.parts.items()
        }
        self._load_optimizer_states()
        stacked = over_seeds(template, self.params)
        self.nets = (stacked.actor, stacked.critic)
        # Over the seeds: the sample and the networks' outputs; V(s') is None with TD(λ) targets.
        next_value_dim = None if first.lambda_returns is not None else 0
        self._loss_terms = vmap(first.loss_terms, in_dims=(0, 0, next_value_dim, 0))

    def losses(self, sample: dict) -> dict[str, torch.Tensor]:
        """Each seed's :meth:`TDActorCritic.losses` on its mini-batch of ``sample`` (S, |B|, ...), each (S, ...)."""
        return self._loss_terms(sample, *self.algos[0].network_outputs(sample, self.nets))

    def _layout(self, name: str, stacked: torch.Tensor) -> torch.Tensor:
        """A stacked tensor of parameter ``name`` (S, ...) in the layout it is kept in (and back)."""
        return stacked.transpose(-1, -2).contiguous() if name in self.transposed else stacked

    def _seed_view(self, name: str, stacked: torch.Tensor) -> torch.Tensor:
        """The stacked tensor of ``name`` (or of its Adam moments) as the seeds' parameters are shaped."""
        return stacked.transpose(-1, -2) if name in self.transposed else stacked

    def _views(self) -> dict[str, torch.Tensor]:
        return {name: self._seed_view(name, tensor) for name, tensor in self.params.items()}

    def _load_optimizer_states(self) -> None:
        """Adam's moments from each seed's optimizer (a resumed run's), stacked like the parameters."""
        for part, (names, optimizers) in self.parts.items():
            stacked = self.optimizers[part]
            for name in names:
                states = [opt.state.get(self.sources[s][self.index[name]]) for s, opt in enumerate(optimizers)]
                if all(state is None or not state for state in states):
                    continue
                steps = {float(state["step"]) for state in states}
                if len(steps) != 1:
                    raise ValueError(f"the seeds' optimizers are at different steps {sorted(steps)}: not one stack")
                stacked.state[self.params[name]] = {
                    "step": states[0]["step"].clone(),
                    "exp_avg": self._layout(name, torch.stack([state["exp_avg"] for state in states])),
                    "exp_avg_sq": self._layout(name, torch.stack([state["exp_avg_sq"] for state in states])),
                }

    def write_back(self) -> None:
        """Each seed's optimizer state into its own optimizer (a checkpoint saves them from there);
        parameters are written back after every update already."""
        for part, (names, optimizers) in self.parts.items():
            stacked = self.optimizers[part]
            for name in names:
                state = stacked.state.get(self.params[name])
                if not state:
                    continue
                exp_avg, exp_avg_sq = (
                    self._seed_view(name, state["exp_avg"]),
                    self._seed_view(name, state["exp_avg_sq"]),
                )
                for s, optimizer in enumerate(optimizers):
                    optimizer.state[self.sources[s][self.index[name]]] = {
                        "step": state["step"].clone(),
                        "exp_avg": exp_avg[s].contiguous().clone(),
                        "exp_avg_sq": exp_avg_sq[s].contiguous().clone(),
                    }

    @torch.no_grad()
    def _write_parameters(self) -> None:
        views = self._views()
        for s, sources in enumerate(self.sources):
            torch._foreach_copy_(sources, [views[name][s] for name in self.names])

    def _clip(self, names: list[str]) -> torch.Tensor:
        """Each seed's gradients scaled as clip_grad_norm_ scales a single run's; returns the norms (S,)."""
        grads = [self.params[name].grad for name in names]
        norm = torch.stack([g.flatten(1).norm(dim=1) for g in grads]).norm(dim=0)
        scale = (self.config.max_grad_norm / (norm + 1e-6)).clamp_max(1.0)
        for g in grads:
            g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
        return norm

    def _step(self, sample: dict) -> dict[str, torch.Tensor]:
        for optimizer in self.optimizers.values():
            optimizer.zero_grad(set_to_none=True)
        out = self.losses(sample)
        total_loss(out).sum().backward()  # the seeds' losses share no parameter: each gets its own gradient
        logs = {
            "loss_actor": out["loss_objective"].detach(),
            "loss_critic": out["loss_critic"].detach(),
            "grad_norm_actor": self._clip(self.parts["actor"][0]),
            "grad_norm_critic": self._clip(self.parts["critic"][0]),
        }
        for optimizer in self.optimizers.values():
            optimizer.step()
        for name, logged in DIAGNOSTICS.items():
            if name in out:
                logs[logged] = out[name].detach().float().reshape(len(self.algos), -1).mean(1)
        td_error = out["advantage"].flatten(1)
        logs.update(td_error_mean=td_error.mean(1), td_error_abs=td_error.abs().mean(1))
        return logs

    def update(self, batches, streams) -> list[dict[str, float]]:
        """One iteration's steps for every seed on its batch; returns each seed's logged means."""
        indices = []
        for algo, batch, stream in zip(self.algos, batches, streams):
            with stream:  # the seed's replay draws, as in a run of its own
                indices.append(algo.draw_index(batch))
        # The seeds' mini-batches gathered and stacked REPLAYED_STEPS steps at a time, each chunk
        # (<= REPLAYED_STEPS, S, |B|, ...): one stack per key and chunk instead of S selections and a
        # stack per key and step, where all steps at once would be 0.7 GB of observations at S = 10.
        steps_logs = []
        for chunks in zip(*(index.split(REPLAYED_STEPS) for index in indices)):
            parts = [algo.replayed(chunk) for algo, chunk in zip(self.algos, chunks)]
            stacked = {key: torch.stack([part[key] for part in parts], 1) for key in parts[0]}
            for k in range(len(chunks[0])):
                steps_logs.append(self._step({key: column[k] for key, column in stacked.items()}))
        self._write_parameters()
        for algo in self.algos:
            algo.updates += len(indices[0])
        names = list(steps_logs[0])
        means = torch.stack([torch.stack([logs[name] for logs in steps_logs]).float().mean(0) for name in names])
        return [dict(zip(names, seed_means)) for seed_means in means.T.tolist()]
