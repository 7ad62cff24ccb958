"""Two costs behind the stacked TD step (docs/experiments/2026-12-17-seeds-together.md, "On an AMD EPYC core"):

    python bench/stack_layouts.py [--algo commnet_ctde] [--rounds 5] [--threads 1] [--compile]

1. ten seeds' gradient steps as one stack of 10, two stacks of 5 or five stacks of 2 (StackedTD on
   the same 40 mini-batches per seed, the layouts taking turns round by round), in ms per seed-step;
   a smaller stack keeps its parameters and Adam moments in cache but runs more operators;
2. ``torch.exp`` of a masked policy's 35 200 log-probabilities (S = 10 x 32 transitions x 10 agents
   x 11 actions) in range and at the inputs below about -87.3 that every masked logit gives, which
   is why ``masked_log_softmax`` clamps before its exponential;
3. with ``--compile``, the one stack of 10's step with its losses through ``torch.compile``
   (Inductor, static shapes) against eager, taking turns round by round.

Run it with nothing else on the machine. Prints the tables and writes
bench/results/stack_layouts.{json,md}.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from _report import RESULTS, at_least, report_header, write_report
from seeds_throughput import seeded_draws

SEEDS, STEPS = 10, 40
LAYOUTS = {"one stack of 10": (10,), "two stacks of 5": (5, 5), "five stacks of 2": (2,) * 5}


def layouts(algo: str, rounds: int) -> dict[str, list[float]]:
    from uam_torchrl.algorithms.stacked_td import StackedTD

    algos, columns = seeded_draws(algo, SEEDS)

    def stacks(sizes):
        built, start = [], 0
        for size in sizes:
            group = range(start, start + size)
            samples = [_stacked(columns, group, i) for i in range(STEPS)]
            built.append((StackedTD([algos[k] for k in group]), samples))
            start += size
        return built

    built = {name: stacks(sizes) for name, sizes in LAYOUTS.items()}

    def steps(layout):
        for i in range(STEPS):
            for stacked, samples in layout:
                stacked._step(samples[i])

    times = {name: [] for name in LAYOUTS}
    for _ in range(rounds):
        for name, layout in built.items():
            steps(layout)  # warm
            start = time.perf_counter()
            steps(layout)
            times[name].append((time.perf_counter() - start) / STEPS / SEEDS * 1e3)
    return times


def compiled_step(algo: str, rounds: int) -> dict[str, list[float]]:
    """ms per stacked step of ten seeds, eager and with its losses compiled (compile s too)."""
    from uam_torchrl.algorithms.stacked_td import StackedTD

    algos, columns = seeded_draws(algo, SEEDS)
    samples = [_stacked(columns, range(SEEDS), i) for i in range(STEPS)]
    stacked = StackedTD(algos)
    losses = {"eager": stacked.losses, "compiled": torch.compile(stacked.losses, dynamic=False)}
    start = time.perf_counter()
    stacked.losses = losses["compiled"]
    stacked._step(samples[0])
    times = {"compile_s": [time.perf_counter() - start], **{name: [] for name in losses}}
    for _ in range(rounds):
        for name, loss in losses.items():
            stacked.losses = loss
            for sample in samples[:5]:  # warm
                stacked._step(sample)
            start = time.perf_counter()
            for sample in samples:
                stacked._step(sample)
            times[name].append((time.perf_counter() - start) / STEPS * 1e3)
    return times


def _stacked(columns: list[dict], group: range, step: int) -> dict:
    """Mini-batch ``step`` of the seeds in ``group``, stacked along the seed dimension."""
    return {key: torch.stack([columns[k][key][step] for k in group]) for key in columns[0]}


def exponentials(rounds: int) -> dict[str, float]:
    shape = (SEEDS, 32, 10, 11)
    inputs = {"in range (-1)": -1.0, "at -87 (the clamp)": -87.0, "at -87.5": -87.5, "at -100": -100.0}
    result = {}
    for name, value in inputs.items():
        x = torch.full(shape, value)
        x.exp()
        best = float("inf")
        for _ in range(rounds):
            start = time.perf_counter()
            for _ in range(50):
                x.exp()
            best = min(best, (time.perf_counter() - start) / 50 * 1e6)
        result[name] = best
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="commnet_ctde")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--compile", action="store_true", help="also time the stacked step with torch.compile")
    parser.add_argument("--out", default=str(RESULTS / "stack_layouts"))
    args = parser.parse_args()
    at_least("--rounds", args.rounds, 1)
    torch.set_num_threads(args.threads)
    report = {
        **report_header("stack_layouts", args.threads),
        "algo": args.algo,
        "ms_per_seed_step": layouts(args.algo, args.rounds),
        "exp_us": exponentials(args.rounds),
    }
    if args.compile:
        report["compiled_ms_per_stacked_step"] = compiled_step(args.algo, args.rounds)
    lines = [
        f"Stack layouts of {SEEDS} seeds of {args.algo} (`python bench/stack_layouts.py`, {report['date']}, "
        f"{report['cpu']}, torch {report['torch']}, {args.threads} thread(s); {STEPS} steps per round, "
        f"{args.rounds} rounds, layouts taking turns):",
        "",
        "| layout | ms per seed-step, median | fastest round |",
        "|---|---|---|",
    ]
    for name, times in report["ms_per_seed_step"].items():
        lines.append(f"| {name} | {statistics.median(times):.2f} | {min(times):.2f} |")
    lines += ["", f"`torch.exp` of {SEEDS * 32 * 10 * 11} floats (best of {args.rounds} x 50):", ""]
    lines += ["| input | µs |", "|---|---|"]
    lines += [f"| {name} | {us:.0f} |" for name, us in report["exp_us"].items()]
    if args.compile:
        compiled = report["compiled_ms_per_stacked_step"]
        lines += [
            "",
            f"The stack of {SEEDS}'s step, its losses eager or through `torch.compile` "
            f"(compiled in {compiled['compile_s'][0]:.0f} s):",
            "",
            "| loss | ms per stacked step, median | fastest round |",
            "|---|---|---|",
        ]
        for name in ("eager", "compiled"):
            lines.append(f"| {name} | {statistics.median(compiled[name]):.2f} | {min(compiled[name]):.2f} |")
    write_report(args.out, report, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
