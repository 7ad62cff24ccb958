"""What training several seeds in one process would save (issue #8, `make paper` within 90 min):
Algorithm 1's gradient steps of S seeds as one step over parameters stacked along a seed dimension
(torch.func.vmap over the project's own TDActorCritic.losses), against S separate steps.

    python docs/experiments/scripts/stacked_update.py [--algos commnet_ctde,iac] [--seeds 5] [--threads 1]

A measurement for a decision, not a training mode: the project trains one seed per process. Fills
each seed's replay from one 64-episode rollout, times one iteration's updates (640 steps, as
training runs them) per seed and then stacked, and checks whether a seed's parameters after a few
stacked steps equal, bit for bit, those of the same stacked code run with that seed alone (S = 1):
only then could `run.py seed=<k>` and a stacked sweep give the same runs. Run it with nothing else
on the machine. Prints the figures and writes docs/experiments/results/stacked_update.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from torch import nn
from torch.func import functional_call, stack_module_state, vmap

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "experiments" / "results"
sys.path.insert(0, str(ROOT / "bench"))  # bench/profile_update.py fills the replays
import profile_update  # noqa: E402

from uam_torchrl.algorithms.stacked_td import _plain  # noqa: E402  (the training mode's, since 2026-12-17)


class _Nets(nn.Module):
    """An algorithm's actor and critic networks as one module, so that functional_call can swap
    in one seed's parameters while ``TDActorCritic.losses`` runs unchanged."""

    def __init__(self, algo):
        super().__init__()
        self.actor = algo.actor_net
        self.critic = algo.critic.module
        self.losses = algo.losses  # reads self.actor and self.critic through the algorithm

    def forward(self, sample: dict) -> torch.Tensor:
        out = self.losses(sample)
        return out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)


def filled(name: str, seed: int, num_envs: int):
    algo, batch = profile_update.filled(name, num_envs, seed)
    algo.update(batch.clone())  # fills the replay, first Adam steps
    return algo, batch


class StackedSeeds:
    """S seeds' actor and critic parameters stacked along dim 0, one Adam each (fused, elementwise,
    so stacking does not change it), gradient norms clipped per seed."""

    def __init__(self, algos):
        for algo in algos:  # the bench's own algorithms, after their separate timing
            algo.actor_net = _plain(algo.actor_net)
        self.algos = algos
        self.template = _Nets(algos[0])
        params, _ = stack_module_state([_Nets(a) for a in algos])
        self.params = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
        config = algos[0].config
        self.max_grad_norm = config.max_grad_norm
        self.groups = {
            part: [p for k, p in self.params.items() if k.startswith(part + ".")] for part in ("actor", "critic")
        }
        self.optimizers = [
            torch.optim.Adam(self.groups["actor"], lr=config.lr_actor, fused=True),
            torch.optim.Adam(self.groups["critic"], lr=config.lr_critic, fused=True),
        ]
        self.loss = vmap(lambda params, sample: functional_call(self.template, params, (sample,)))

    def _clip(self, params) -> None:
        grads = [p.grad for p in params]
        norm = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0).sqrt()  # (S,)
        scale = (self.max_grad_norm / (norm + 1e-6)).clamp_max(1.0)
        for g in grads:
            g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))

    def step(self, sample: dict) -> None:
        for optimizer in self.optimizers:
            optimizer.zero_grad(set_to_none=True)
        self.loss(self.params, sample).sum().backward()
        self._clip(self.groups["actor"])
        self._clip(self.groups["critic"])
        for optimizer in self.optimizers:
            optimizer.step()


def samples(algos, steps: int, size: int) -> list[dict]:
    """``steps`` mini-batches of ``size`` per seed, drawn as training draws them, stacked over seeds."""
    keys = algos[0].sample_keys
    drawn = [a.replay.sample(steps * size) for a in algos]
    columns = {key: torch.stack([d.get(key).unflatten(0, (steps, size)) for d in drawn], 1) for key in keys}
    return [{key: column[k] for key, column in columns.items()} for k in range(steps)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default="commnet_ctde,iac")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=640, help="timed steps (one iteration of Algorithm 1)")
    parser.add_argument("--check-steps", type=int, default=10, help="steps of the bit-for-bit check")
    parser.add_argument("--num-envs", type=int, default=64, help="episodes in each seed's replay")
    parser.add_argument("--threads", type=int, default=1, help="1: as make paper runs each job")
    parser.add_argument("--out", type=Path, default=RESULTS / "stacked_update.json")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error(f"--seeds {args.seeds}: expected an integer >= 1")
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as train() does

    results = {}
    for name in args.algos.split(","):
        pairs = [filled(name, seed, args.num_envs) for seed in range(args.seeds)]
        algos = [a for a, _ in pairs]
        size = algos[0].config.replay_batch_size
        start = time.perf_counter()
        before = sum(a.updates for a in algos)
        for algo, batch in pairs:
            algo.update(batch.clone())
        separate_ms = 1e3 * (time.perf_counter() - start) / (sum(a.updates for a in algos) - before)

        stacked = StackedSeeds(algos)
        batches = samples(algos, args.steps, size)
        stacked.step(batches[0])  # warm-up
        start = time.perf_counter()
        for sample in batches:
            stacked.step(sample)
        stacked_ms = 1e3 * (time.perf_counter() - start) / (args.steps * args.seeds)

        # Bit for bit: seed s inside the stack against the same code with seed s alone.
        check = samples(algos, args.check_steps, size)
        together = StackedSeeds(algos)
        alone = [StackedSeeds([a]) for a in algos]
        for sample in check:
            together.step(sample)
            for s, single in enumerate(alone):
                single.step({key: value[s : s + 1] for key, value in sample.items()})
        max_diff = max(
            (together.params[k][s] - single.params[k][0]).abs().max().item()
            for s, single in enumerate(alone)
            for k in together.params
        )
        results[name] = {
            "separate_ms_per_seed_step": separate_ms,
            "stacked_ms_per_seed_step": stacked_ms,
            "speedup": separate_ms / stacked_ms,
            "stacked_equals_alone_bitwise": max_diff == 0.0,
            "max_abs_param_difference": max_diff,
        }
        print(
            f"{name:14s} separate {separate_ms:.3f} ms, stacked x{args.seeds} {stacked_ms:.3f} ms per seed-step "
            f"({separate_ms / stacked_ms:.2f}x); seed in stack == seed alone: {max_diff == 0.0} "
            f"(max |diff| {max_diff:.3g} after {args.check_steps} steps)",
            flush=True,
        )

    meta = {
        "benchmark": "stacked_update",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "seeds": args.seeds,
        "steps": args.steps,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({**meta, "algorithms": results}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
