"""The stacked TD step with its networks run over the seeds (models/seeds.py) against the way it was
before, ``torch.func.vmap`` over each seed's whole loss, measured side by side:

    python bench/seed_networks.py [--algos commnet_ctde,hybrid,dnn] [--seeds 10] [--rounds 150] [--threads 1]

For each trainer, S seeds are built as `seed=k` builds them and draw their mini-batches of one
rollout (``seeded_draws``). Each round runs one whole gradient step (losses, backward, per-seed
clipping, fused Adam) of each variant in turn, on the same mini-batch, cycling through the seeds'
first 40 mini-batches, and each variant's matrix products replayed alone (their shapes and
strides as recorded below autograd and vmap): the variants alternate step by step, so the
machine's drift (tens of % over minutes) falls on all alike. Reports the median ms per step. (One
seed's own step is not timed here: between stacked steps its parameters are out of cache and it
runs 20-30 % slower than in a run of its own; bench/seeds_throughput.py gives the gain against one
seed.) Run it with nothing else on the machine. Prints the table and writes
bench/results/seed_networks.{json,md}.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from _report import RESULTS, at_least, report_header, write_report
from seeds_throughput import _recorded_gemms, _replay, seeded_draws
from torch import nn
from torch.func import functional_call, vmap

from uam_torchrl.algorithms.base import total_loss

BATCHES = 40  # the seeds' mini-batches cycled through (seeded_draws: 4 episodes x 10 agents each)


def whole_loss_vmapped(stacked):
    """StackedTD.losses as it was before: vmap over each seed's whole TDActorCritic.losses, the
    networks swapped in by functional_call with the seeds' stacked parameters."""
    from uam_torchrl.algorithms.stacked_td import _Nets

    first = stacked.algos[0]

    class Losses(nn.Module):
        def __init__(self):
            super().__init__()
            nets = _Nets(first)
            self.actor, self.critic = nets.actor, nets.critic

        def forward(self, sample):
            return first.loss_terms(sample, *first.network_outputs(sample, (self.actor, self.critic)))

    template = Losses()
    seeds = vmap(lambda params, sample: functional_call(template, params, (sample,)))
    return lambda sample: seeds(stacked._views(), sample)


def measure(algo: str, seeds: int, rounds: int) -> dict:
    from uam_torchrl.algorithms.stacked_td import StackedTD

    algos, columns = seeded_draws(algo, seeds)
    samples = [{key: torch.stack([c[key][i] for c in columns]) for key in columns[0]} for i in range(BATCHES)]
    stacked = StackedTD(algos)
    losses = {"vmap over the whole loss (before)": whole_loss_vmapped(stacked), "networks over seeds (now)": None}
    now = stacked.losses

    def stacked_step(variant):
        def step(i):
            stacked.losses = now if losses[variant] is None else losses[variant]
            stacked._step(samples[i])

        return step

    variants = {name: stacked_step(name) for name in losses}
    # Each variant's matrix products (forward and backward) replayed alone, with their shapes and
    # strides: whether the two run their products at the same speed.
    for name, loss in losses.items():
        loss = now if loss is None else loss
        products = _recorded_gemms(lambda: total_loss(loss(samples[0])).sum().backward())
        variants[f"{name}: its products alone"] = lambda i, products=products: _replay(products)
    times = {name: [] for name in variants}
    for round_ in range(rounds + 5):  # the first 5 warm up
        for name, step in variants.items():
            start = time.perf_counter()
            step(round_ % BATCHES)
            if round_ >= 5:
                times[name].append((time.perf_counter() - start) * 1e3)
    stacked.losses = now
    return {
        "ms_per_step": {name: statistics.median(values) for name, values in times.items()},
        "p25_ms_per_step": {name: sorted(values)[len(values) // 4] for name, values in times.items()},
    }


def table(report: dict) -> str:
    lines = [
        f"The stacked TD step, networks over seeds against vmap over the whole loss (`python "
        f"bench/seed_networks.py`, {report['date']}, {report['cpu']}, torch {report['torch']}, "
        f"{report['threads']} thread(s), S = {report['seeds']}, median of {report['rounds']} steps per "
        "variant, the variants alternating step by step):",
        "",
        "| trainer | vmap over the whole loss (before), ms | networks over seeds (now), ms | now / before "
        "| their products alone: before, now, ms |",
        "|---|---|---|---|---|",
    ]
    for algo, row in report["trainers"].items():
        before, now, products_before, products_now = row["ms_per_step"].values()
        lines.append(
            f"| {algo} | {before:.2f} | {now:.2f} | {now / before:.3f} | {products_before:.2f}, {products_now:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default="commnet_ctde,hybrid,dnn")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=150, help="timed steps per variant (after 5 warm-up steps)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS / "seed_networks"))
    args = parser.parse_args()
    at_least("--seeds", args.seeds, 2, "a stack has at least 2 seeds")
    at_least("--rounds", args.rounds, 1)
    torch.set_num_threads(args.threads)
    report = {
        **report_header("seed_networks", args.threads),
        "seeds": args.seeds,
        "rounds": args.rounds,
        "trainers": {},
    }
    for algo in args.algos.split(","):
        report["trainers"][algo] = measure(algo, args.seeds, args.rounds)
        print(f"{algo}: " + ", ".join(f"{k} {v:.2f} ms" for k, v in report["trainers"][algo]["ms_per_step"].items()))
    write_report(args.out, report, table(report))


if __name__ == "__main__":
    main()
